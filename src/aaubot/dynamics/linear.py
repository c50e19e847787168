"""Linear state-space model for control design (seed eq. 5.29-5.30, 7.1-7.5).

State x = (theta, theta') in seed order (38), input u = joint torques, output y = theta::

    x' = [[0, I], [A21, A22]] x + B u        (5.29)
    y  = [I, 0] x                            (5.30)

A21 = d theta''/d theta, A22 = d theta''/d theta' and B = d theta''/d tau of eq. 5.28 on the
pinned-toe model, from Pinocchio's analytical ABA derivatives (Carpentier & Mansard 2018)
plus the friction and toe-spring terms: with f = ABA(q, v, tau_M - diag(mu) v - K q - C v),

    A21 = dABA/dq - M^-1 K,   A22 = dABA/dv - M^-1 (diag(mu) + C),   B = M^-1 S^T

(K, C the toe spring stiffness/damping on joints 1, 14; S selects the actuated joints).
The seed linearised numerically with ``linmod``; :func:`linearize_finite_difference` does
the same by central differences and is the check and the benchmark baseline.

Inputs: the 17 actuated joints by default (seed 5.5.4: "38 states, 17 inputs and 19
outputs"); ``inputs="all"`` gives 19, as eq. 7.1 writes B as 38 x 19 (deviation Y7).
Operating point: by default the upright zero pose of Fig. 7.4 with zero rates and the
gravity-compensating torque on the actuated joints.  The toes are passive, so the zero pose
is not an equilibrium of the pinned model (gravity tips it about the toe); like ``linmod``
the affine drift f(x0, u0) is left out of (A, B) and reported as ``drift``.

Discretisation: zero-order hold at Ts = 0.004 s (eq. 7.5, 250 Hz).  Controllability and
observability by the PBH (sensitivity-matrix) test of eq. 7.1-7.4: the minimum over the
eigenvalues of rank [A - lambda I, B] and rank [A - lambda I; C].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.linalg import expm

from aaubot.dynamics.rigid import PinnedToeDynamics, pinned_toe_dynamics
from aaubot.errors import ConfigError
from aaubot.robot.joints import ACTUATED, JOINT_NAMES, N_JOINTS, Joint

SAMPLE_TIME_S = 0.004
"""Controller sample time (seed eq. 7.5: 250 Hz)."""
N_STATES = 2 * N_JOINTS


@dataclass(frozen=True)
class LinearModel:
    """Continuous (A, B, C, D) and ZOH-discrete (Ad, Bd) models, seed order."""

    A: np.ndarray  # (38, 38)
    B: np.ndarray  # (38, m)
    C: np.ndarray  # (19, 38)
    D: np.ndarray  # (19, m)
    Ad: np.ndarray
    Bd: np.ndarray
    sample_time_s: float
    support: str
    theta0_rad: np.ndarray
    tau0_nm: np.ndarray  # operating-point torque on all 19 joints (0 on passive ones)
    input_joints: tuple[Joint, ...]
    drift: np.ndarray  # f(x0, u0): state rate at the operating point (0 at an equilibrium)

    @property
    def state_names(self) -> list[str]:
        return [f"theta_{n}" for n in JOINT_NAMES] + [f"theta_dot_{n}" for n in JOINT_NAMES]

    @property
    def input_names(self) -> list[str]:
        return [f"tau_{j.joint_name}" for j in self.input_joints]

    @property
    def output_names(self) -> list[str]:
        return [f"theta_{n}" for n in JOINT_NAMES]

    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)

    def discrete_poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.Ad)

    def unstable_modes(self, tol: float = 1e-9) -> int:
        """Number of poles with Re(lambda) > tol (continuous time)."""
        return int(np.sum(self.poles().real > tol))

    def controllable_rank(self) -> int:
        """min_i rank [A - lambda_i I, B] (eq. 7.1-7.2)."""
        return pbh_rank(self.A, self.B, "controllability")

    def observable_rank(self) -> int:
        """min_i rank [A - lambda_i I; C] (eq. 7.3-7.4)."""
        return pbh_rank(self.A, self.C, "observability")


def _rank(M: np.ndarray, rtol: float) -> int:
    s = np.linalg.svd(M, compute_uv=False)
    return int(np.sum(s > rtol * s[0])) if s.size and s[0] > 0 else 0


def pbh_rank(A: np.ndarray, BC: np.ndarray, kind: str, rtol: float = 1e-10) -> int:
    """Popov-Belevitch-Hautus rank (seed eq. 7.1 / 7.3): the minimum over the eigenvalues
    of A of the rank of [A - lambda I, B] (controllability) or [A - lambda I; C]
    (observability).  Rank by SVD: singular values above ``rtol`` times the largest."""
    n = A.shape[0]
    lam = np.linalg.eigvals(A)
    ranks = []
    for lmb in lam:
        Al = A - lmb * np.eye(n)
        M = np.hstack([Al, BC]) if kind == "controllability" else np.vstack([Al, BC])
        ranks.append(_rank(M, rtol))
    return int(min(ranks))


def zoh(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation (eq. 7.5): expm([[A, B], [0, 0]] Ts)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * Ts)
    return E[:n, :n], E[:n, n:]


def _input_joints(inputs: str) -> tuple[Joint, ...]:
    if inputs == "actuated":
        return ACTUATED
    if inputs == "all":
        return tuple(Joint)
    raise ConfigError(f"inputs must be 'actuated' (17) or 'all' (19), not {inputs!r}")


def operating_torque_nm(dyn: PinnedToeDynamics, theta0: np.ndarray,
                        input_joints: tuple[Joint, ...]) -> np.ndarray:
    """Gravity-compensating torque G(theta0) - tau_spring(theta0) on the input joints."""
    need = dyn.gravity_nm(theta0) - dyn.toe_spring_torque_nm(theta0)
    tau = np.zeros(N_JOINTS)
    idx = [j.index for j in input_joints]
    tau[idx] = need[idx]
    return tau


def _continuous_from_derivatives(dyn, dq, dv, minv, input_idx):
    """Assemble (A, B) in seed order from Pinocchio-order derivative blocks."""
    P = dyn.v_index
    A21 = dq[np.ix_(P, P)] - minv[np.ix_(P, P)] * dyn.toe_stiffness[None, :]
    A22 = dv[np.ix_(P, P)] - minv[np.ix_(P, P)] * (dyn.viscous_nms + dyn.toe_damping)[None, :]
    A = np.zeros((N_STATES, N_STATES))
    A[:N_JOINTS, N_JOINTS:] = np.eye(N_JOINTS)
    A[N_JOINTS:, :N_JOINTS] = A21
    A[N_JOINTS:, N_JOINTS:] = A22
    B = np.zeros((N_STATES, len(input_idx)))
    B[N_JOINTS:] = minv[np.ix_(P, P)][:, input_idx]
    return A, B


def _prepare(support, theta0, theta_dot0, tau0, inputs):
    dyn = pinned_toe_dynamics(support) if isinstance(support, str) else support
    joints = _input_joints(inputs)
    th0 = np.zeros(N_JOINTS) if theta0 is None else np.asarray(theta0, float)
    thd0 = np.zeros(N_JOINTS) if theta_dot0 is None else np.asarray(theta_dot0, float)
    if th0.shape != (N_JOINTS,) or thd0.shape != (N_JOINTS,):
        raise ConfigError(f"operating point needs {N_JOINTS} angles and rates")
    t0 = operating_torque_nm(dyn, th0, joints) if tau0 is None else np.asarray(tau0, float)
    return dyn, joints, th0, thd0, t0


def linearize(support: str | PinnedToeDynamics = "right", theta0=None, theta_dot0=None,
              tau0=None, inputs: str = "actuated",
              sample_time_s: float = SAMPLE_TIME_S) -> LinearModel:
    """Linearise eq. 5.28 about (theta0, theta_dot0, tau0) with analytical derivatives."""
    dyn, joints, th0, thd0, t0 = _prepare(support, theta0, theta_dot0, tau0, inputs)
    q, v = dyn.q(th0), dyn.v(thd0)
    tau_total = dyn.v(dyn.applied_torque_nm(th0, thd0, t0))
    m, d = dyn.model, dyn.data
    pin.computeABADerivatives(m, d, q, v, tau_total)
    minv = np.triu(d.Minv) + np.triu(d.Minv, 1).T
    input_idx = [j.index for j in joints]
    A, B = _continuous_from_derivatives(dyn, d.ddq_dq, d.ddq_dv, minv, input_idx)
    drift = np.concatenate([thd0, dyn.seed(d.ddq)])
    return _finish(A, B, dyn, th0, t0, joints, drift, sample_time_s)


def _finish(A, B, dyn, th0, t0, joints, drift, Ts) -> LinearModel:
    if not Ts > 0:
        raise ConfigError(f"sample time must be > 0 s, got {Ts!r}")
    C = np.hstack([np.eye(N_JOINTS), np.zeros((N_JOINTS, N_JOINTS))])
    D = np.zeros((N_JOINTS, B.shape[1]))
    Ad, Bd = zoh(A, B, Ts)
    return LinearModel(A, B, C, D, Ad, Bd, float(Ts), dyn.support, th0.copy(), t0.copy(),
                       tuple(joints), drift)


def linearize_finite_difference(support: str | PinnedToeDynamics = "right", theta0=None,
                                theta_dot0=None, tau0=None, inputs: str = "actuated",
                                sample_time_s: float = SAMPLE_TIME_S,
                                eps: float = 1e-6) -> LinearModel:
    """The naive way (as ``linmod``): central differences of the forward dynamics (eq.
    5.28), 2 * (38 + m) ABA calls.  Check and benchmark baseline for :func:`linearize`."""
    dyn, joints, th0, thd0, t0 = _prepare(support, theta0, theta_dot0, tau0, inputs)
    input_idx = [j.index for j in joints]

    def f(th, thd, tau):
        return dyn.forward_dynamics(th, thd, tau)

    A = np.zeros((N_STATES, N_STATES))
    A[:N_JOINTS, N_JOINTS:] = np.eye(N_JOINTS)
    for k in range(N_JOINTS):
        e = np.zeros(N_JOINTS)
        e[k] = eps
        A[N_JOINTS:, k] = (f(th0 + e, thd0, t0) - f(th0 - e, thd0, t0)) / (2 * eps)
        A[N_JOINTS:, N_JOINTS + k] = (f(th0, thd0 + e, t0) - f(th0, thd0 - e, t0)) / (2 * eps)
    B = np.zeros((N_STATES, len(input_idx)))
    for c, k in enumerate(input_idx):
        e = np.zeros(N_JOINTS)
        e[k] = eps
        B[N_JOINTS:, c] = (f(th0, thd0, t0 + e) - f(th0, thd0, t0 - e)) / (2 * eps)
    drift = np.concatenate([thd0, f(th0, thd0, t0)])
    return _finish(A, B, dyn, th0, t0, joints, drift, sample_time_s)


def plot_pole_map(lin: LinearModel, path, discrete: bool = False) -> None:
    """Pole map of the linear model (seed Fig. 7.5) to an image file."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = lin.discrete_poles() if discrete else lin.poles()
    fig, ax = plt.subplots(figsize=(6, 5))
    ax.plot(p.real, p.imag, "x", ms=8, color="tab:red")
    if discrete:
        t = np.linspace(0, 2 * np.pi, 400)
        ax.plot(np.cos(t), np.sin(t), "k:", lw=0.8)
        ax.set_aspect("equal")
    else:
        ax.axvline(0.0, color="k", lw=0.8, ls=":")
        # the passive swing toe gives one very fast pole: a symmetric-log real axis keeps
        # the slow (and the unstable) poles readable
        ax.set_xscale("symlog", linthresh=10.0)
    ax.set_xlabel("real axis" + ("" if discrete else " [1/s]"))
    ax.set_ylabel("imaginary axis" + ("" if discrete else " [1/s]"))
    unstable = lin.unstable_modes()
    kind = f"ZOH Ts = {lin.sample_time_s:g} s" if discrete else "continuous"
    ax.set_title(f"Pole map, SSP-{lin.support[0].upper()} pinned-toe model ({kind}), "
                 f"{unstable} unstable", fontsize=9)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


__all__ = ["N_STATES", "SAMPLE_TIME_S", "LinearModel", "linearize",
           "linearize_finite_difference", "operating_torque_nm", "pbh_rank", "plot_pole_map",
           "zoh"]
