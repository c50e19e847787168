"""LQR, Kalman gain and reference scaling (seed eq. 7.5-7.14, 7.36)."""

import numpy as np
import pytest

from aaubot.control.lqg import (
    LQG,
    LQGDesign,
    discretize,
    dlqr,
    is_controllable,
    is_observable,
    kalman_gain,
    refi,
)


def test_dlqr_scalar_matches_the_riccati_equation():
    # x+ = a x + b u: the DARE is scalar, P = a^2 P - (a b P)^2 / (r + b^2 P) + q.
    a, b, q, r = 1.2, 0.5, 3.0, 2.0
    L = dlqr(np.array([[a]]), np.array([[b]]), np.array([[q]]), np.array([[r]]))
    # solve the scalar DARE by fixed-point iteration (it converges for a stabilisable pair)
    P = q
    for _ in range(10_000):
        P = a * a * P - (a * b * P) ** 2 / (r + b * b * P) + q
    assert L[0, 0] == pytest.approx(a * b * P / (r + b * b * P), rel=1e-9)  # rounding only
    assert abs(a - b * L[0, 0]) < 1.0  # closed loop stable


def test_kalman_gain_is_the_limit_of_the_recursion_of_eq_7_10_to_7_14():
    rng = np.random.default_rng(1)
    Phi = np.array([[1.0, 0.004], [0.02, 0.999]])
    H = np.array([[1.0, 0.0]])
    Q, R = np.diag([1e-6, 1e-3]), np.array([[1e-4]])
    P = np.eye(2) * rng.uniform(0.1, 1.0)
    for _ in range(20_000):  # eq. 7.11, 7.12, 7.14
        Pm = Phi @ P @ Phi.T + Q
        K = Pm @ H.T @ np.linalg.inv(H @ Pm @ H.T + R)
        P = (np.eye(2) - K @ H) @ Pm
    np.testing.assert_allclose(kalman_gain(Phi, H, Q, R), K, rtol=1e-6)  # iteration converged


def test_discretize_zoh_of_a_double_integrator():
    Phi, Gamma = discretize(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), 0.004)
    np.testing.assert_allclose(Phi, [[1.0, 0.004], [0.0, 1.0]], atol=1e-15)
    np.testing.assert_allclose(Gamma, [[0.004**2 / 2], [0.004]], atol=1e-15)  # exact ZOH


def test_reference_scaling_gives_zero_steady_state_error():
    # an unstable pendulum-like plant (the torso model's structure)
    A = np.array([[0.0, 1.0], [18.0, -1.0]])
    B = np.array([[0.0], [0.25]])
    d = LQGDesign.design(A, B, np.array([[1.0, 0.0]]), 0.004, np.diag([1e4, 10.0]),
                         np.array([[0.1]]), np.diag([1e-8, 1e-3]), np.array([[1e-8]]),
                         np.array([[1.0, 0.0]]))
    assert np.all(np.abs(d.closed_loop_poles) < 1) and np.all(np.abs(d.observer_poles) < 1)
    ctl = LQG(d)
    x = np.zeros(2)
    r = np.array([0.1])
    for _ in range(5000):  # 20 s of the discrete closed loop on the exact model
        u = ctl.update(d.H @ x, r)
        x = d.Phi @ x + d.Gamma @ u
    assert x[0] == pytest.approx(0.1, abs=1e-9)  # refi: exact on the design model
    np.testing.assert_allclose(d.Nx[:, 0], [1.0, 0.0], atol=1e-12)


def test_refi_rejects_an_unreachable_reference():
    from aaubot.errors import ConfigError

    # x1 decays on its own and no input reaches it: x1 = 1 is no steady state
    with pytest.raises(ConfigError):
        refi(np.array([[0.5, 0.0], [0.0, 0.5]]), np.array([[0.0], [1.0]]),
             np.array([[1.0, 0.0]]))


def test_pbh_tests_of_eq_7_1_and_7_3():
    Phi = np.diag([1.1, 0.5])
    assert is_controllable(Phi, np.array([[1.0], [1.0]]))
    assert not is_controllable(Phi, np.array([[1.0], [0.0]]))  # mode 0.5 unreachable
    assert is_observable(Phi, np.array([[1.0, 1.0]]))
    assert not is_observable(Phi, np.array([[0.0, 1.0]]))


def test_doubling_dare_agrees_with_scipys_qz_solution():
    """:func:`solve_dare` (structured doubling) against scipy's QZ solution on a random
    stabilisable 30-state plant with an unstable mode and integrators (eigenvalue 1, as in
    strategy A's augmented designs): the same stabilizing solution to rounding."""
    from scipy.linalg import solve_discrete_are

    from aaubot.control.lqg import solve_dare

    rng = np.random.default_rng(4)
    n, m = 30, 8
    A = np.eye(n) + 0.004 * rng.normal(size=(n, n))
    A[0, 0] = 1.05  # an unstable mode
    B = 0.004 * rng.normal(size=(n, m))
    Q, R = np.diag(rng.uniform(1.0, 1e4, n)), np.diag(rng.uniform(0.1, 1.0, m))
    P, P_qz = solve_dare(A, B, Q, R), solve_discrete_are(A, B, Q, R)
    # 1e-8: the two methods' rounding on a DARE of condition ~1e4 (measured 1e-12)
    np.testing.assert_allclose(P, P_qz, rtol=1e-8, atol=1e-8 * np.abs(P_qz).max())
    L = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    assert np.max(np.abs(np.linalg.eigvals(A - B @ L))) < 1.0


def test_dare_falls_back_to_qz_for_an_unstabilisable_plant():
    """A mode that no input reaches and that is unstable has no stabilizing solution: the
    doubling result is refused and scipy's solver says so (an error, not a wrong gain)."""
    from aaubot.control.lqg import solve_dare

    A = np.diag([1.1, 0.5])
    B = np.array([[0.0], [1.0]])  # the unstable first state is not controllable
    with pytest.raises((np.linalg.LinAlgError, ValueError)):
        solve_dare(A, B, np.eye(2), np.eye(1))
