"""Joint torques from inverse dynamics and the energy of a trajectory (seed eq. 6.5).

Seed eq. 6.5 averages the signed power, P = 1/T int tau . thetadot dt.  Over a periodic,
nearly static gait the signed work is ~0 (gravity is conservative), so it cannot rank
trajectories; we report the positive mechanical work the motors deliver,

    E = int sum_j |tau_j thetadot_j| dt      (J),   and   P = E / T      (W),

over the 17 actuated joints (the toes are passive springs), deviation G8.

Torques: Pinocchio RNEA on the floating-base model gives tau_full = M(q) a + h(q, v); the
ground supplies the base wrench through the support sole(s) (contact Jacobians J_c):

    J_c,base^T f = tau_full[:6],        tau = tau_full[6:] - J_c,joints^T f.

In single support the 6x6 system is square; in double support the 12 contact wrench
components are the least-squares (minimum-norm) solution -- the real split depends on the
feet's compliance (App. D), an approximation we accept for ranking.  Base velocity and
acceleration are finite differences of the commanded pelvis poses (pin.difference).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from aaubot.dynamics.phases import SupportPhase
from aaubot.kinematics.model import RobotModel, default_model, sole_frame_name
from aaubot.robot.joints import ACTUATED


def contact_sides(phase: SupportPhase) -> tuple[str, ...]:
    """Feet on the ground in a phase (the named foot in SSP, both in DSP)."""
    if phase.is_double_support:
        return ("right", "left")
    return (phase.side,)


def _configurations(robot: RobotModel, q_seed: np.ndarray, pelvis_position_m: np.ndarray,
                    pelvis_rotation: np.ndarray) -> np.ndarray:
    out = np.empty((len(q_seed), robot.model.nq))
    for i in range(len(q_seed)):
        out[i] = robot.q_pin(q_seed[i], pin.SE3(pelvis_rotation[i], pelvis_position_m[i]))
    return out


def _rates(robot: RobotModel, qs: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """v, a (N, nv) by central differences on the configuration manifold."""
    n = len(qs)
    nv = robot.model.nv
    v = np.zeros((n, nv))
    for i in range(n):
        i0, i1 = max(i - 1, 0), min(i + 1, n - 1)
        if i1 > i0:
            v[i] = pin.difference(robot.model, qs[i0], qs[i1]) / (t[i1] - t[i0])
    a = np.gradient(v, t, axis=0)
    return v, a


def joint_torques(time_s: np.ndarray, q_seed: np.ndarray, pelvis_position_m: np.ndarray,
                  pelvis_rotation: np.ndarray, phases, robot: RobotModel | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(tau (N, 19) N m, qdot (N, 19) rad/s) along a trajectory, support soles as contacts."""
    robot = robot or default_model()
    model, data = robot.model, robot.data
    t = np.asarray(time_s, dtype=float)
    qs = _configurations(robot, q_seed, pelvis_position_m, pelvis_rotation)
    v, a = _rates(robot, qs, t)
    frame_ids = {s: model.getFrameId(sole_frame_name(s)) for s in ("right", "left")}
    tau_seed = np.zeros((len(t), len(robot.v_index)))
    for i in range(len(t)):
        tau = pin.rnea(model, data, qs[i], v[i], a[i])
        pin.computeJointJacobians(model, data, qs[i])
        pin.updateFramePlacements(model, data)
        Js = [pin.getFrameJacobian(model, data, frame_ids[s], pin.LOCAL_WORLD_ALIGNED)
              for s in contact_sides(phases[i])]
        J = np.vstack(Js)  # (6k, nv)
        f, *_ = np.linalg.lstsq(J[:, :6].T, tau[:6], rcond=None)
        tau_j = tau[6:] - J[:, 6:].T @ f
        tau_seed[i] = tau_j[robot.v_index - 6]
    qd = v[:, robot.v_index]
    return tau_seed, qd


def energy_j(time_s: np.ndarray, tau_nm: np.ndarray, qd_rad_s: np.ndarray) -> float:
    """E = int sum_j |tau_j qd_j| dt over the actuated joints (trapezoid rule), J."""
    idx = [j.index for j in ACTUATED]
    p = np.abs(tau_nm[:, idx] * qd_rad_s[:, idx]).sum(axis=1)
    return float(np.trapezoid(p, time_s))


def trajectory_energy_j(time_s, q_seed, pelvis_position_m, pelvis_rotation, phases,
                        robot: RobotModel | None = None) -> float:
    tau, qd = joint_torques(time_s, q_seed, pelvis_position_m, pelvis_rotation, phases, robot)
    return energy_j(time_s, tau, qd)


__all__ = ["contact_sides", "energy_j", "joint_torques", "trajectory_energy_j"]
