"""Zero moment point from motion (seed eq. 2.4-2.8) and from a contact wrench.

For links n with mass m_n, CoM P_n, inertia J_n (world axes), angular velocity w_n, the
ground must supply the wrench (about the world origin O)

    F   = sum m_n (Pdd_n - g)
    M_O = sum [ m_n P_n x (Pdd_n - g) + J_n wd_n + w_n x J_n w_n ]

and the ZMP on the ground plane z = h is where the horizontal moment of that wrench
vanishes (eq. 2.2-2.3):

    x_zmp = (h F_x - M_O,y) / F_z,     y_zmp = (h F_y + M_O,x) / F_z.

With h = 0 this is exactly eq. 2.7-2.8 (the seed's J_y wd_y term is the rotational term
written for principal axes); for static motion it is the GCoM (eq. 2.1).  The same
formula applied to the base wrench of Pinocchio's RNEA gives an independent check.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from aaubot.kinematics.batch import BatchKinematics, BatchState
from aaubot.robot.description import GRAVITY_M_S2

GRAVITY_VECTOR = np.array([0.0, 0.0, -GRAVITY_M_S2])


def zmp_from_wrench(force_n: np.ndarray, moment_about_origin_nm: np.ndarray,
                    ground_z_m: float = 0.0) -> np.ndarray:
    """(N, 2) ZMP of the ground wrench (force, moment about the world origin)."""
    F = np.atleast_2d(force_n)
    M = np.atleast_2d(moment_about_origin_nm)
    if np.any(F[:, 2] <= 0):
        raise ValueError("the ground cannot pull: F_z <= 0 (robot in flight or falling)")
    x = (ground_z_m * F[:, 0] - M[:, 1]) / F[:, 2]
    y = (ground_z_m * F[:, 1] + M[:, 0]) / F[:, 2]
    return np.stack([x, y], axis=1)


def ground_wrench_from_links(mass_kg, com_m, com_acc_m_s2, inertia_world, omega, omega_dot):
    """(F (N,3), M_O (N,3)) the ground must supply; arrays (N, L, ...), masses (L,)."""
    acc = com_acc_m_s2 - GRAVITY_VECTOR
    f_links = mass_kg[None, :, None] * acc
    F = f_links.sum(axis=1)
    Jw = np.einsum("nlij,nlj->nli", inertia_world, omega)
    Hdot = np.einsum("nlij,nlj->nli", inertia_world, omega_dot) + np.cross(omega, Jw)
    M = (np.cross(com_m, f_links) + Hdot).sum(axis=1)
    return F, M


def zmp_from_links(mass_kg, com_m, com_acc_m_s2, inertia_world, omega, omega_dot,
                   ground_z_m: float = 0.0) -> np.ndarray:
    """(N, 2) ZMP from link motion, seed eq. 2.6-2.8 (rotational terms included)."""
    F, M = ground_wrench_from_links(mass_kg, com_m, com_acc_m_s2, inertia_world, omega,
                                    omega_dot)
    return zmp_from_wrench(F, M, ground_z_m)


def _angular_velocity(R: np.ndarray, time_s: np.ndarray) -> np.ndarray:
    """omega from hat(omega) = Rdot R^T (world frame), central differences in time."""
    Rdot = np.gradient(R, time_s, axis=0)
    W = Rdot @ np.swapaxes(R, -1, -2)
    return 0.5 * np.stack([W[..., 2, 1] - W[..., 1, 2], W[..., 0, 2] - W[..., 2, 0],
                           W[..., 1, 0] - W[..., 0, 1]], axis=-1)


def zmp_from_trajectory(time_s: np.ndarray, state: BatchState, kin: BatchKinematics,
                        ground_z_m: float = 0.0) -> np.ndarray:
    """(N, 2) ZMP along a sampled trajectory (eq. 2.7-2.8), accelerations and angular rates
    by second-order finite differences in time (np.gradient, exact for quadratics)."""
    t = np.asarray(time_s, dtype=float)
    if t.ndim != 1 or len(t) != len(state.com_m) or len(t) < 3:
        raise ValueError("time_s must be a 1-D array matching the states, at least 3 samples")
    vel = np.gradient(state.link_com_m, t, axis=0)
    acc = np.gradient(vel, t, axis=0)
    omega = _angular_velocity(state.link_rotation, t)
    omega_dot = np.gradient(omega, t, axis=0)
    R = state.link_rotation
    inertia_world = R @ kin.inertia_local[None] @ np.swapaxes(R, -1, -2)
    return zmp_from_links(kin.mass, state.link_com_m, acc, inertia_world, omega, omega_dot,
                          ground_z_m)


def zmp_rnea(robot, q: np.ndarray, v: np.ndarray, a: np.ndarray,
             ground_z_m: float = 0.0) -> np.ndarray:
    """(2,) ZMP from the free-flyer wrench of Pinocchio's RNEA (an independent check: the
    base wrench RNEA returns for an unsupported robot is what the ground must supply)."""
    tau = pin.rnea(robot.model, robot.data, q, v, a)
    # tau[:6] is the free-flyer wrench in the pelvis frame; rnea does not refresh data.oMi,
    # so the pelvis placement is taken from q itself.
    f_world = pin.XYZQUATToSE3(q[:7]).act(pin.Force(tau[:6]))
    return zmp_from_wrench(f_world.linear[None], f_world.angular[None], ground_z_m)[0]


def zmp_pinocchio(robot, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                  ground_z_m: float = 0.0) -> np.ndarray:
    """(2,) ZMP of eq. 2.6 from Pinocchio's link velocities/accelerations (analytic rates)."""
    ls = robot.link_states(q, v, a)
    return zmp_from_links(ls.mass_kg, ls.com_m[None], ls.com_acceleration_m_s2[None],
                          ls.inertia_world_kg_m2[None], ls.angular_velocity_rad_s[None],
                          ls.angular_acceleration_rad_s2[None], ground_z_m)[0]
