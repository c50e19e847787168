"""Double-support dynamics: the seed's blend (eq. 5.31-5.33) and the closed chain.

The seed (5.5.3) approximates DSP by blending the two pinned-toe models::

    tau_DSP = rho tau_L + (1 - rho) tau_R                                 (5.31)
    rho_1 = |P_R - P_ZMP| / (|P_L - P_ZMP| + |P_R - P_ZMP|)               (5.32)
    rho = clip(rho_1, 0, 1)                                               (5.33)

P_L, P_R are the feet's origins (the sole frames at the toe joints) and P_ZMP is the ZMP
of the motion (eq. 2.7-2.8; here from Pinocchio's centroidal momentum rate on the SSP
chain of the rear foot, :meth:`PinnedToeDynamics.ground_wrench`, and
:func:`aaubot.kinematics.zmp.zmp_from_wrench`).  Since tau is linear in theta'', the blend
of torques is the blend of the models: M = rho M_L + (1 - rho) M_R, likewise V and G, so
:func:`blend_forward_dynamics` solves theta'' = M_DSP^-1 (tau - V_DSP - G_DSP).

The physically correct alternative (:class:`ClosedChainDSP`): root the tree at one toe (the
SSP model of that side) and hold the other toe link fixed on the ground with a 6-D contact
constraint J theta'' + Jdot theta' = 0; forward dynamics by the KKT system

    [M  J^T] [ theta'']   [tau - V - G]
    [J   0 ] [ -lambda] = [ -gamma    ]

with lambda the ground's wrench on the front toe link (its local frame).  The blend's
accelerations in general violate that constraint (the feet drift apart);
:func:`compare_dsp` reports by how much, together with the load split each model implies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from aaubot.dynamics.rigid import PinnedToeDynamics, pinned_toe_dynamics
from aaubot.errors import ConfigError
from aaubot.kinematics.zmp import zmp_from_wrench
from aaubot.robot.joints import N_JOINTS


def rho_from_zmp(p_zmp, p_left, p_right) -> float:
    """Weight rho of the SSP-L model (seed eq. 5.32-5.33); positions on the ground plane
    (x, y) or 3-D."""
    z, pl, pr = (np.asarray(a, float)[:2] for a in (p_zmp, p_left, p_right))
    dl, dr = np.linalg.norm(pl - z), np.linalg.norm(pr - z)
    if dl + dr == 0:
        raise ConfigError("rho: both feet at the ZMP (feet coincide)")
    return float(np.clip(dr / (dl + dr), 0.0, 1.0))


@dataclass(frozen=True)
class BlendTerms:
    rho: float
    zmp_m: np.ndarray  # (2,) in the frame of the ``frame_side`` toe (on the ground)
    p_left_m: np.ndarray
    p_right_m: np.ndarray
    M: np.ndarray
    V: np.ndarray
    G: np.ndarray


class DSPBlend:
    """The seed's DSP model from the two SSP models (eq. 5.31-5.33).

    ``frame_side`` picks whose toe frame is the world for the ZMP and the foot positions (the
    rear foot: DSP-L -> "left", as the seed's chain starts from the rear foot)."""

    def __init__(self, frame_side: str = "left"):
        self.left: PinnedToeDynamics = pinned_toe_dynamics("left")
        self.right: PinnedToeDynamics = pinned_toe_dynamics("right")
        self.frame_side = frame_side
        self.frame_model = self.left if frame_side == "left" else self.right

    def zmp_and_feet(self, theta, theta_dot, theta_ddot) -> tuple[np.ndarray, np.ndarray,
                                                                   np.ndarray]:
        """ZMP of the motion (eq. 2.7-2.8) and the two sole-frame origins, ground plane."""
        d = self.frame_model
        f, n = d.ground_wrench(theta, theta_dot, theta_ddot)
        zmp = zmp_from_wrench(f, n)[0]
        pl = d.frame_placement(theta, "left_sole").translation[:2]
        pr = d.frame_placement(theta, "right_sole").translation[:2]
        return zmp, pl, pr

    def rho(self, theta, theta_dot, theta_ddot) -> float:
        return rho_from_zmp(*self.zmp_and_feet(theta, theta_dot, theta_ddot))

    def terms(self, theta, theta_dot, theta_ddot=None, rho: float | None = None
              ) -> BlendTerms:
        """Blended M, V, G.  ``rho`` None: from the ZMP of the motion (needs theta'')."""
        if rho is None:
            if theta_ddot is None:
                raise ConfigError("rho from the ZMP needs the accelerations theta''")
            zmp, pl, pr = self.zmp_and_feet(theta, theta_dot, theta_ddot)
            rho = rho_from_zmp(zmp, pl, pr)
        else:
            zmp = pl = pr = np.full(2, np.nan)
            if not 0.0 <= rho <= 1.0:
                raise ConfigError(f"rho must lie in [0, 1] (eq. 5.33), got {rho!r}")
        L, R = self.left, self.right
        M = rho * L.mass_matrix(theta) + (1 - rho) * R.mass_matrix(theta)
        V = rho * L.coriolis_nm(theta, theta_dot) + (1 - rho) * R.coriolis_nm(theta, theta_dot)
        G = rho * L.gravity_nm(theta) + (1 - rho) * R.gravity_nm(theta)
        return BlendTerms(float(rho), zmp, pl, pr, M, V, G)

    def inverse_dynamics_nm(self, theta, theta_dot, theta_ddot, rho: float | None = None
                            ) -> np.ndarray:
        """tau_DSP = rho tau_L + (1 - rho) tau_R (eq. 5.31)."""
        if rho is None:
            rho = self.rho(theta, theta_dot, theta_ddot)
        return rho * self.left.inverse_dynamics_nm(theta, theta_dot, theta_ddot) + \
            (1 - rho) * self.right.inverse_dynamics_nm(theta, theta_dot, theta_ddot)

    def forward_dynamics(self, theta, theta_dot, tau_motor_nm, rho: float,
                         friction: bool = True, springs: bool = True) -> np.ndarray:
        """theta'' = M_DSP^-1 (tau_M - tau_F + tau_s - V_DSP - G_DSP) for a given rho.

        (rho from the ZMP would need theta'' itself; pass the rho of the previous step, as a
        simulation of the seed's model does.)"""
        t = self.terms(theta, theta_dot, rho=rho)
        tau = self.left.applied_torque_nm(theta, theta_dot, tau_motor_nm, friction, springs)
        return np.linalg.solve(t.M, tau - t.V - t.G)


@dataclass(frozen=True)
class ClosedChainResult:
    theta_ddot: np.ndarray  # (19,) seed order
    contact_wrench: np.ndarray  # (6,) ground on the front toe link: force, moment (local)
    constraint_residual: float  # |J theta'' + gamma| (0 up to rounding)


class ClosedChainDSP:
    """Both feet on the ground: the ``root`` toe pinned (tree root), the other toe link
    held by a 6-D constraint at its current placement."""

    def __init__(self, root: str = "left"):
        self.dyn = pinned_toe_dynamics(root)
        self.root = root
        self.front = "right" if root == "left" else "left"
        self.frame_id = self.dyn.model.getFrameId(f"{self.front}_toe_link")

    def constraint(self, theta, theta_dot) -> tuple[np.ndarray, np.ndarray]:
        """(J (6 x 19) seed order, gamma (6,)) of the front toe link, LOCAL frame:
        its spatial acceleration is J theta'' + gamma."""
        d = self.dyn
        m, data = d.model, d.data
        q, v = d.q(theta), d.v(theta_dot)
        pin.forwardKinematics(m, data, q, v, np.zeros(m.nv))
        pin.updateFramePlacements(m, data)
        gamma = pin.getFrameAcceleration(m, data, self.frame_id,
                                         pin.ReferenceFrame.LOCAL).vector.copy()
        J = pin.computeFrameJacobian(m, data, q, self.frame_id, pin.ReferenceFrame.LOCAL)
        return J[:, d.v_index], gamma

    def forward_dynamics(self, theta, theta_dot, tau_motor_nm, friction: bool = True,
                         springs: bool = True) -> ClosedChainResult:
        d = self.dyn
        M = d.mass_matrix(theta)
        h = d.coriolis_nm(theta, theta_dot) + d.gravity_nm(theta)
        tau = d.applied_torque_nm(theta, theta_dot, tau_motor_nm, friction, springs)
        J, gamma = self.constraint(theta, theta_dot)
        n = N_JOINTS
        K = np.zeros((n + 6, n + 6))
        K[:n, :n], K[:n, n:], K[n:, :n] = M, J.T, J
        rhs = np.concatenate([tau - h, -gamma])
        sol = np.linalg.lstsq(K, rhs, rcond=None)[0]  # J may lose rank at singular poses
        acc, lam = sol[:n], -sol[n:]
        return ClosedChainResult(acc, lam, float(np.linalg.norm(J @ acc + gamma)))

    def inverse_dynamics_nm(self, theta, theta_dot, theta_ddot) -> tuple[np.ndarray, np.ndarray]:
        """Actuator torques (19, zero on the toes' motors) of least norm and the contact
        wrench for a constraint-consistent motion: M a + h - tau_passive = S^T tau + J^T lambda.

        The closed chain is over-actuated (17 motors, 13 DoF): the internal force is fixed
        by taking the least-norm actuator torques."""
        d = self.dyn
        a = np.asarray(theta_ddot, float)
        b = d.inverse_dynamics_nm(theta, theta_dot, a) - d.toe_spring_torque_nm(theta, theta_dot) \
            + d.friction_torque_nm(theta_dot)
        J, _ = self.constraint(theta, theta_dot)
        S = np.zeros((len(d.actuated_index), N_JOINTS))
        S[np.arange(len(d.actuated_index)), d.actuated_index] = 1.0
        # eliminate lambda: project on the complement of range(J^T)
        P = np.eye(N_JOINTS) - J.T @ np.linalg.pinv(J.T)
        tau_act = np.linalg.lstsq(P @ S.T, P @ b, rcond=None)[0]
        lam = np.linalg.lstsq(J.T, b - S.T @ tau_act, rcond=None)[0]
        tau = np.zeros(N_JOINTS)
        tau[d.actuated_index] = tau_act
        return tau, lam


@dataclass(frozen=True)
class DSPComparison:
    """The seed's blend against the closed chain for the same state and torques."""

    rho_zmp: float  # eq. 5.32-5.33 from the closed-chain motion's ZMP
    rho_load: float  # share of the vertical ground force under the left foot (closed chain)
    theta_ddot_blend: np.ndarray
    theta_ddot_closed: np.ndarray
    blend_constraint_residual: float  # |J a_blend + gamma|: how fast the blend's feet part
    closed_constraint_residual: float
    acceleration_difference: float  # max |a_blend - a_closed|, rad/s^2


def compare_dsp(theta, theta_dot, tau_motor_nm, root: str = "left") -> DSPComparison:
    """Forward dynamics of one DSP state by the seed's blend and by the closed chain.

    rho for the blend comes from the ZMP of the closed-chain motion (the physically
    consistent one), so the comparison isolates the blend itself."""
    cc = ClosedChainDSP(root)
    res = cc.forward_dynamics(theta, theta_dot, tau_motor_nm)
    blend = DSPBlend(frame_side=root)
    rho = blend.rho(theta, theta_dot, res.theta_ddot)
    a_blend = blend.forward_dynamics(theta, theta_dot, tau_motor_nm, rho)
    J, gamma = cc.constraint(theta, theta_dot)
    # vertical load split: total ground force from the motion, front foot from lambda
    f_total, _ = cc.dyn.ground_wrench(theta, theta_dot, res.theta_ddot)
    R_front = cc.dyn.frame_placement(theta, f"{cc.front}_toe_link").rotation
    fz_front = float((R_front @ res.contact_wrench[:3])[2])
    fz_left = fz_front if cc.front == "left" else float(f_total[2]) - fz_front
    return DSPComparison(rho, fz_left / float(f_total[2]), a_blend, res.theta_ddot,
                         float(np.linalg.norm(J @ a_blend + gamma)), res.constraint_residual,
                         float(np.abs(a_blend - res.theta_ddot).max()))


__all__ = ["BlendTerms", "ClosedChainDSP", "ClosedChainResult", "DSPBlend", "DSPComparison",
           "compare_dsp", "rho_from_zmp"]
