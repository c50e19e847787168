"""Strategy A's gain schedule along the reference: one LQG per knot (deviations KA1, KA2).

A knot is a tick of the reference where a new design is made, at the reference pose of
that tick: where the planned support changes (single support left / right, double
support), where the reference has moved more than ``knot_spacing_deg`` on some joint since
the last knot, or (double support) the planned load share has changed by more than
``knot_share_step``.  A design is used from its knot to the next; designs are made when
first needed and kept; with ``reuse_deg`` > 0 a knot whose pose is within that of an earlier
design's (every joint; same kind, load share within 0.02) takes that design instead.

Designs (all discrete, ZOH at the control period, eq. 7.5; LQR eq. 7.6-7.7 with integral
action, steady-state Kalman gain eq. 7.10-7.14 / K8):

* **single support** (``ssp-right`` / ``ssp-left``): the seed's 38-state SSP model (eq.
  5.29-5.30) with the support toe held by the flat sole (K10), coordinates = the 19 joints
  (N = I), integral on the 17 actuated joints' errors, weights eq. 7.8-7.9 (SSP-L: their
  mirror image);
* **double support** (``dsp``): the flat-feet closed chain
  (:mod:`aaubot.dynamics.closed_chain_linear`), 11 coordinates xi with theta = theta_0 + N xi,
  integral on N^T (r - theta), weights eq. 7.8 mapped to the chain (N^T Q N, the mean of the
  SSP-R and SSP-L weights), eq. 7.9 the mean of both sides.  The static torque of the design
  carries the planned load split (``load share``): in a double support between two single
  supports the share of the next support foot rises from 0 to 1 (cosine in time), so the
  feed-forward meets the single-support one at both ends.

Every design's state estimate is in joint space (theta, theta'); a design's Kalman filter
runs in its own coordinates (xi = N^T (theta - theta_0)), so switching designs carries the
estimate and the integral over.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import block_diag

from aaubot.control.lqg import dlqr, kalman_gain
from aaubot.control.reference import Trajectory
from aaubot.dynamics.closed_chain_linear import FlatFeetChain, linearize_flat_feet
from aaubot.dynamics.phases import SupportPhase
from aaubot.errors import ConfigError
from aaubot.robot.joints import ACTUATED, N_JOINTS, TOES, Joint

ACT = np.array([j.index for j in ACTUATED])
MIRROR = np.array([13, 12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 0, 14, 15, 16, 18, 17])
"""Index of each joint's left/right mirror (SSP-R joint i <-> SSP-L joint MIRROR[i])."""
SSP_R, SSP_L, DSP = "ssp-right", "ssp-left", "dsp"


@dataclass(frozen=True)
class DesignWeights:
    """Weights of one design: Q on (theta, theta') (38), R on the 17 actuated inputs,
    the integral weight and the Kalman noise intensities."""

    q: np.ndarray
    r: np.ndarray
    integral_weight: float
    kalman_q: float  # position states
    kalman_r: float
    kalman_q_velocity: float  # velocity states


@dataclass(frozen=True)
class Design:
    """One knot's LQG (module docstring).  theta = theta_0 + N xi; x = (xi, xi');
    u = u_ff - L (x_hat - x_ref) - L_i H_z z with z the joint-space error integral."""

    kind: str
    knot: int
    theta0: np.ndarray  # (19,)
    N: np.ndarray  # (19, r)
    Hz: np.ndarray  # (n_z, 19): integral coordinates
    Phi: np.ndarray
    Gamma: np.ndarray
    L: np.ndarray  # (17, 2 r)
    Li: np.ndarray  # (17, n_z)
    K: np.ndarray  # (2 r, r)
    u0: np.ndarray  # (17,)
    front_share: float  # dsp: load share of the chain's front foot; nan otherwise
    closed_loop_poles: np.ndarray
    wrench_filter: np.ndarray | None = None  # dsp: (17, 17) feedback split by the load share
    wrench_map: np.ndarray | None = None  # dsp: (17, 6) torque for a front-wrench change

    @property
    def n_coord(self) -> int:
        return self.N.shape[1]


def _lqg(Phi, Gamma, Hz, N, w: DesignWeights, T: float):
    """LQR with the error integral z(k+1) = z(k) + T H_z (r - theta) and the Kalman gain
    on y = xi."""
    n, m = Phi.shape[0], Gamma.shape[1]
    r = N.shape[1]
    Q = block_diag(N.T @ np.diag(w.q[:N_JOINTS]) @ N, N.T @ np.diag(w.q[N_JOINTS:]) @ N)
    R = np.diag(w.r)
    Hx = np.hstack([Hz @ N, np.zeros((Hz.shape[0], r))])
    nz = Hz.shape[0]
    Phi_a = np.block([[Phi, np.zeros((n, nz))], [-T * Hx, np.eye(nz)]])
    Gamma_a = np.vstack([Gamma, np.zeros((nz, m))])
    La = dlqr(Phi_a, Gamma_a, block_diag(Q, w.integral_weight * np.eye(nz)), R)
    H = np.hstack([np.eye(r), np.zeros((r, r))])
    Qn = np.diag(np.concatenate([np.full(r, w.kalman_q), np.full(r, w.kalman_q_velocity)]))
    K = kalman_gain(Phi, H, Qn, w.kalman_r * np.eye(r))
    return La[:, :n], La[:, n:], K, np.linalg.eigvals(Phi_a - Gamma_a @ La)


def design_single_support(support: str, theta0: np.ndarray, w: DesignWeights,
                          flat_foot_stiffness_nm_per_rad: float, period_s: float,
                          knot: int = 0) -> Design:
    """SSP design at ``theta0`` (module docstring)."""
    from aaubot.dynamics.linear import linearize
    from aaubot.dynamics.rigid import PinnedToeDynamics

    dyn = PinnedToeDynamics(support)
    toe = Joint.RIGHT_TOE if support == "right" else Joint.LEFT_TOE
    dyn.toe_stiffness[toe.index] = flat_foot_stiffness_nm_per_rad
    lin = linearize(dyn, theta0=theta0, sample_time_s=period_s)
    N = np.eye(N_JOINTS)
    Hz = np.zeros((len(ACT), N_JOINTS))
    Hz[np.arange(len(ACT)), ACT] = 1.0
    L, Li, K, poles = _lqg(lin.Ad, lin.Bd, Hz, N, w, period_s)
    return Design(SSP_R if support == "right" else SSP_L, knot, lin.theta0_rad, N, Hz,
                  lin.Ad, lin.Bd, L, Li, K, lin.tau0_nm[ACT], float("nan"), poles)


def design_double_support(chain: FlatFeetChain, theta0: np.ndarray, front_share: float,
                          w: DesignWeights, period_s: float, knot: int = 0,
                          share_feedback: bool = True) -> Design:
    """Flat-feet closed-chain design at ``theta0`` with the front foot carrying
    ``front_share`` of the weight (module docstring)."""
    th = np.asarray(theta0, float).copy()
    th[[t.index for t in TOES]] = 0.0
    wrench = chain.load_split_wrench(th, front_share)
    lin = linearize_flat_feet(chain, th, wrench, period_s)
    Hz = lin.N.T
    L, Li, K, poles = _lqg(lin.Ad, lin.Bd, Hz, lin.N, w, period_s)
    P = chain.share_filter(th, front_share) if share_feedback else None
    return Design(DSP, knot, th, lin.N, Hz, lin.Ad, lin.Bd, L, Li, K, lin.u0_nm,
                  float(front_share), poles, P, chain.wrench_map(th))


def _kind(phase: SupportPhase) -> str:
    if phase.is_double_support:
        return DSP
    return SSP_L if phase.side == "left" else SSP_R


def _segments(kinds: list[str]) -> list[tuple[int, int, str]]:
    out, a = [], 0
    for k in range(1, len(kinds) + 1):
        if k == len(kinds) or kinds[k] != kinds[a]:
            out.append((a, k, kinds[a]))
            a = k
    return out


class GainSchedule:
    """Knots and lazily made designs along one reference (module docstring).

    :meth:`left_share`: the planned share of the weight on the left foot: 1 in SSP-L, 0 in
    SSP-R; in double support the share that puts both feet's CoPs at their contact centres
    (the reference CoM projected on the segment between them), blended, over the
    ``share_blend_fraction`` of the segment next to a single support, into a cosine that
    meets that single support's 0 or 1 (no jump of the feed-forward at lift-off and
    touchdown)."""

    def __init__(self, reference: Trajectory, weights: dict[str, DesignWeights],
                 period_s: float, flat_foot_stiffness_nm_per_rad: float,
                 knot_spacing_deg: float, knot_share_step: float, share_feedback: bool = True,
                 share_blend_fraction: float = 0.3, reuse_deg: float = 0.0,
                 reuse_share: float = 0.02):
        if not knot_spacing_deg > 0 or not knot_share_step > 0:
            raise ConfigError("strategy_a: knot_spacing_deg and knot_share_step must be > 0")
        self.reference = reference
        self.share_feedback = share_feedback
        self.weights = weights
        self.period_s = period_s
        self.flat_foot_stiffness = flat_foot_stiffness_nm_per_rad
        self.chain = FlatFeetChain("left")  # front = right: share_front = 1 - share_left
        n = reference.n
        kinds = [_kind(reference.phase(k)) for k in range(n)]
        self.kind = kinds
        # planned share: 1 / 0 in single support; in double support the share that centres
        # both CoPs (CoM projection), blended into a cosine towards the neighbouring single
        # support's value over the ``share_blend_fraction`` of the segment next to it
        self._ramp = np.full(n, np.nan)
        self._beta = np.zeros(n)
        self._share_cache: dict[int, float] = {}
        segs = _segments(kinds)
        for i, (a, b, kind) in enumerate(segs):
            if kind == DSP:
                s0 = self._neighbour_share(segs, i - 1, reference.q_rad[a])
                s1 = self._neighbour_share(segs, i + 1, reference.q_rad[b - 1])
                x = (np.arange(a, b) - a) / max(b - 1 - a, 1)
                self._ramp[a:b] = s0 + (s1 - s0) * 0.5 * (1 - np.cos(np.pi * x))
                f = share_blend_fraction
                beta = np.zeros(b - a)
                if i > 0 and segs[i - 1][2] != DSP:
                    beta = np.maximum(beta, 1 - x / f)
                if i + 1 < len(segs) and segs[i + 1][2] != DSP:
                    beta = np.maximum(beta, 1 - (1 - x) / f)
                self._beta[a:b] = np.clip(beta, 0.0, 1.0)
        self.share_left = np.where(np.array(kinds) == SSP_L, 1.0, 0.0)
        self._segs = segs
        spacing = np.radians(knot_spacing_deg)
        knots = []
        for a, b, kind in segs:
            last = a
            knots.append(a)
            for k in range(a + 1, b):
                moved = np.abs(reference.q_rad[k, ACT] - reference.q_rad[last, ACT]).max()
                if moved > spacing or (kind == DSP and k % 25 == 0 and abs(
                        self.left_share(k) - self.left_share(last)) > knot_share_step):
                    knots.append(k)
                    last = k
        self.knots = np.array(knots, dtype=int)
        self._designs: dict[int, Design] = {}
        self._by_kind: dict[str, list[Design]] = {}
        self.reuse_deg, self.reuse_share = float(reuse_deg), float(reuse_share)
        self.reused = 0

    def _neighbour_share(self, segs, i, q) -> float:
        if 0 <= i < len(segs) and segs[i][2] != DSP:
            return 1.0 if segs[i][2] == SSP_L else 0.0
        return self.centred_share_left(q)

    def centred_share_left(self, q) -> float:
        """Share of the left foot that puts both CoPs at their contact centres: the CoM
        projected on the segment between the centres, clipped to [0, 1]."""
        ch = self.chain
        c = ch.com_m(np.asarray(q, float))[:2]
        cl = ch.sole_placement(q, "left").act(ch.contact_centre_in_sole_m)[:2]
        cr = ch.sole_placement(q, "right").act(ch.contact_centre_in_sole_m)[:2]
        d = cl - cr
        return float(np.clip((c - cr) @ d / (d @ d), 0.0, 1.0))

    def knot_of(self, k: int) -> int:
        k = min(max(int(k), 0), self.reference.n - 1)
        return int(self.knots[np.searchsorted(self.knots, k, side="right") - 1])

    def left_share(self, k: int) -> float:
        """Planned share of the weight on the left foot at tick k (class docstring)."""
        k = min(max(int(k), 0), self.reference.n - 1)
        if self.kind[k] != DSP:
            return float(self.share_left[k])
        v = self._share_cache.get(k)
        if v is None:
            c = self.centred_share_left(self.reference.q_rad[k])
            v = float(c + (self._ramp[k] - c) * self._beta[k])
            self._share_cache[k] = v
        return v

    def front_share(self, k: int) -> float:
        """Load share of the chain's front (right) foot at tick k."""
        return 1.0 - self.left_share(k)

    def _reusable(self, kind: str, q: np.ndarray, share: float) -> Design | None:
        """A design made before at (nearly) this knot's pose: same kind, every joint within
        ``reuse_deg``, load share within ``reuse_share`` (a periodic gait comes back to the
        same poses every stride)."""
        if not self.reuse_deg > 0:
            return None
        qc = np.asarray(q, float).copy()
        qc[[t.index for t in TOES]] = 0.0
        tol = np.radians(self.reuse_deg)
        for d in self._by_kind.get(kind, ()):
            th = d.theta0.copy()
            th[[t.index for t in TOES]] = 0.0
            if np.abs(th - qc).max() <= tol and (kind != DSP or abs(
                    d.front_share - share) <= self.reuse_share):
                return d
        return None

    def design(self, k: int) -> Design:
        j = self.knot_of(k)
        d = self._designs.get(j)
        if d is None:
            q = self.reference.q_rad[j]
            kind = self.kind[j]
            d = self._reusable(kind, q, self.front_share(j))
            if d is not None:
                self._designs[j] = d
                self.reused += 1
                return d
            if kind == DSP:
                d = design_double_support(self.chain, q, self.front_share(j),
                                          self.weights[DSP], self.period_s, j,
                                          self.share_feedback)
            else:
                side = "left" if kind == SSP_L else "right"
                d = design_single_support(side, q, self.weights[kind], self.flat_foot_stiffness,
                                          self.period_s, j)
            self._designs[j] = d
            self._by_kind.setdefault(kind, []).append(d)
        return d

    @property
    def designs_made(self) -> int:
        """Designs computed (reused ones not counted)."""
        return sum(len(v) for v in self._by_kind.values())


__all__ = ["DSP", "MIRROR", "SSP_L", "SSP_R", "Design", "DesignWeights", "GainSchedule",
           "design_double_support", "design_single_support"]
