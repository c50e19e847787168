"""Discrete LQR, Kalman filter and reference scaling (seed 7.2.1, 7.3.3).

* :func:`discretize` -- zero-order hold at the control period (the seed's ``c2d``, eq. 7.5):
  ``x(k+1) = Phi x(k) + Gamma u(k)``.
* :func:`dlqr` -- the gain ``L`` minimising ``sum x'Qx + u'Ru`` (eq. 7.6-7.7), from the
  discrete algebraic Riccati equation (:func:`solve_dare`).
* :func:`solve_dare` -- the DARE's stabilizing solution by the structured doubling
  algorithm, checked by its residual and the closed loop, else scipy's QZ-based
  ``solve_discrete_are``.
* :func:`kalman_gain` -- the steady-state gain of the Kalman filter of eq. 7.10-7.14: the
  limit of the recursion ``P_k^- = Phi P_{k-1} Phi' + Q``, ``K_k = P_k^- H'(H P_k^- H' + R)^-1``,
  ``P_k = (I - K_k H) P_k^-``, i.e. the dual Riccati equation.  Running the filter with the
  constant gain is the recursion after its transient (deviation K8).
* :func:`refi` -- reference scaling of Franklin, Powell and Workman (Digital Control, the
  seed's ``refi.m``): ``N_x``, ``N_u`` such that the reference ``r`` of the states picked
  by ``H_r`` is a steady state, ``[[Phi - I, Gamma], [H_r, 0]] [N_x; N_u] = [0; I]``; the
  control law is ``u = N_u r - L (x_hat - N_x r)`` (eq. 7.36).

:class:`LQG` runs one predictor/corrector step per tick with these matrices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are
from scipy.signal import cont2discrete

from aaubot.errors import ConfigError


def discretize(A: np.ndarray, B: np.ndarray, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold (Phi, Gamma) of ``x' = A x + B u`` (seed eq. 7.5)."""
    n = A.shape[0]
    Phi, Gamma, *_ = cont2discrete((A, B, np.eye(n), np.zeros((n, B.shape[1]))), period_s,
                                   method="zoh")
    return Phi, Gamma


def solve_dare(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
               max_iterations: int = 60) -> np.ndarray:
    """Stabilizing solution P of ``P = A'PA - A'PB (R + B'PB)^-1 B'PA + Q``.

    Structured doubling (Chu, Fan, Lin, Wang 2004, "Structure-preserving algorithms for
    periodic discrete-time algebraic Riccati equations"): ``A_0 = A``, ``G_0 = B R^-1 B'``,
    ``H_0 = Q``, ``W = I + G_k H_k``, ``A_{k+1} = A_k W^-1 A_k``,
    ``G_{k+1} = G_k + A_k W^-1 G_k A_k'``, ``H_{k+1} = H_k + A_k' H_k W^-1 A_k``; ``H_k -> P``
    quadratically.  On strategy A's 55-state designs it takes 11 iterations and a few ms
    where scipy's QZ of the 110 x 110 pencil took 0.8 s, with a smaller residual (1e-15
    against 1e-13 relative; the gains agree to 2e-12).  Accepted only if finite, of
    relative residual <= 1e-9 and with ``A - B L`` stable; otherwise scipy's
    ``solve_discrete_are``."""
    G = B @ np.linalg.solve(R, B.T)
    H = np.array(Q, dtype=float)
    try:
        H = _doubling(A, G, H, max_iterations)
    except np.linalg.LinAlgError:
        H = np.full_like(H, np.nan)  # refused below
    if np.all(np.isfinite(H)):
        S = R + B.T @ H @ B
        L = np.linalg.solve(S, B.T @ H @ A)
        residual = A.T @ H @ A - H - A.T @ H @ B @ L + Q
        if np.linalg.norm(residual) <= 1e-9 * max(1.0, np.linalg.norm(H)) and \
                np.max(np.abs(np.linalg.eigvals(A - B @ L))) < 1.0:
            return H
    return solve_discrete_are(A, B, Q, R)


def _doubling(A: np.ndarray, G: np.ndarray, H: np.ndarray, max_iterations: int) -> np.ndarray:
    """The doubling iteration of :func:`solve_dare`; H_k at convergence (or not finite)."""
    eye = np.eye(A.shape[0])
    Ak = np.array(A, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):  # a divergence is refused by the caller
        for _ in range(max_iterations):
            W = eye + G @ H
            WA = np.linalg.solve(W, Ak)
            G_next = G + Ak @ np.linalg.solve(W, G) @ Ak.T
            H_next = H + WA.T @ H @ Ak  # = A' H W^-1 A (push-through: H W^-1 = W'^-1 H)
            Ak = Ak @ WA
            step = np.linalg.norm(H_next - H, 1) / max(1.0, np.linalg.norm(H_next, 1))
            G, H = 0.5 * (G_next + G_next.T), 0.5 * (H_next + H_next.T)
            if not np.all(np.isfinite(H)):
                break
            if step < 1e-14:
                break
    return H


def dlqr(Phi: np.ndarray, Gamma: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """LQR gain L (m, n) with u = -L x (seed eq. 7.6-7.7)."""
    P = solve_dare(Phi, Gamma, Q, R)
    return np.linalg.solve(R + Gamma.T @ P @ Gamma, Gamma.T @ P @ Phi)


def kalman_gain(Phi: np.ndarray, H: np.ndarray, Qn: np.ndarray, Rn: np.ndarray) -> np.ndarray:
    """Steady-state Kalman gain K (n, p) of eq. 7.12 (filter form: K = P^- H'(H P^- H' + R)^-1)."""
    P = solve_dare(Phi.T, H.T, Qn, Rn)  # a-priori covariance P^-
    return P @ H.T @ np.linalg.inv(H @ P @ H.T + Rn)


def refi(Phi: np.ndarray, Gamma: np.ndarray, Hr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reference scaling (N_x (n, r), N_u (m, r)) of a discrete system (Franklin's refi)."""
    n, m = Gamma.shape
    r = Hr.shape[0]
    M = np.block([[Phi - np.eye(n), Gamma], [Hr, np.zeros((r, m))]])
    rhs = np.vstack([np.zeros((n, r)), np.eye(r)])
    sol, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    if not np.allclose(M @ sol, rhs, atol=1e-8):
        raise ConfigError("reference scaling: the selected states cannot be held at a "
                          "reference (the [[Phi-I, Gamma], [H_r, 0]] system has no solution)")
    return sol[:n], sol[n:]


def is_controllable(Phi: np.ndarray, Gamma: np.ndarray) -> bool:
    """PBH test of seed eq. 7.1: rank [Phi - lambda I, Gamma] = n for every eigenvalue."""
    n = Phi.shape[0]
    return all(np.linalg.matrix_rank(np.hstack([Phi - lam * np.eye(n), Gamma])) == n
               for lam in np.linalg.eigvals(Phi))


def is_observable(Phi: np.ndarray, H: np.ndarray) -> bool:
    """PBH test of seed eq. 7.3."""
    n = Phi.shape[0]
    return all(np.linalg.matrix_rank(np.vstack([Phi - lam * np.eye(n), H])) == n
               for lam in np.linalg.eigvals(Phi))


@dataclass(frozen=True)
class LQGDesign:
    """Matrices of one discrete LQG with reference scaling."""

    Phi: np.ndarray
    Gamma: np.ndarray
    H: np.ndarray
    L: np.ndarray  # LQR gain
    K: np.ndarray  # Kalman gain (filter form)
    Nx: np.ndarray
    Nu: np.ndarray

    @classmethod
    def design(cls, A, B, C, period_s, Qc, Rc, Qk, Rk, Hr) -> LQGDesign:
        Phi, Gamma = discretize(np.asarray(A, float), np.asarray(B, float), period_s)
        H = np.asarray(C, float)
        L = dlqr(Phi, Gamma, np.asarray(Qc, float), np.asarray(Rc, float))
        K = kalman_gain(Phi, H, np.asarray(Qk, float), np.asarray(Rk, float))
        Nx, Nu = refi(Phi, Gamma, np.asarray(Hr, float))
        return cls(Phi, Gamma, H, L, K, Nx, Nu)

    @property
    def closed_loop_poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.Phi - self.Gamma @ self.L)

    @property
    def observer_poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.Phi - self.K @ self.H @ self.Phi)


class LQG:
    """One LQG with explicit state: x_hat (a-posteriori estimate) and the last input."""

    def __init__(self, design: LQGDesign):
        self.d = design
        self._ff = design.Nu + design.L @ design.Nx  # u = -L x_hat + (N_u + L N_x) r
        self.reset()

    def reset(self, x0: np.ndarray | None = None) -> None:
        n = self.d.Phi.shape[0]
        self.x_hat = np.zeros(n) if x0 is None else np.asarray(x0, float).copy()
        self.u_prev = np.zeros(self.d.Gamma.shape[1])
        self._started = x0 is not None

    def update(self, z: np.ndarray, r: np.ndarray, u_min=None, u_max=None) -> np.ndarray:
        """Measurement ``z``, reference ``r`` -> input ``u`` (clipped to [u_min, u_max])."""
        d = self.d
        if not self._started:  # first sample: start from the measurement, at rest
            x = np.zeros(d.Phi.shape[0])
            x[: len(z)] = z
            self.x_hat, self._started = x, True
        x_pred = d.Phi @ self.x_hat + d.Gamma @ self.u_prev  # eq. 7.10
        self.x_hat = x_pred + d.K @ (z - d.H @ x_pred)  # eq. 7.13
        u = self._ff @ r - d.L @ self.x_hat
        if u_min is not None:  # (np.minimum/maximum: a third of np.clip's call cost)
            u = np.maximum(u, u_min)
        if u_max is not None:
            u = np.minimum(u, u_max)
        self.u_prev = u
        return u


__all__ = ["LQG", "LQGDesign", "discretize", "dlqr", "is_controllable", "is_observable",
           "kalman_gain", "refi"]
