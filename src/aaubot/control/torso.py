"""Torso controller: LQG on the waist roll (16) and pitch (17) joints (seed 7.3.3).

Model (eq. 7.24-7.29): each joint is a DC-motor-driven inverted pendulum, the torso's
weight acting at ``|b_t|`` above the joint, viscous friction ``mu`` (Coulomb friction and
the arms neglected, as the seed does)::

    J theta'' = tau_M + sin(theta) |b_t| m g - mu theta'
    x = [theta_16, theta_17, theta_16', theta_17'],  u = [tau_16, tau_17]

linearised (sin theta ~ theta, eq. 7.28) with ``y = [theta_16, theta_17]`` (7.29).  Joint 16
is the roll (x axis) and 17 the pitch (y axis) by Tables 5.5 and K.1; 7.3.3 swaps the
names, so eq. 7.28's J_y belongs to theta_17 and J_x to theta_16 (SEED-NOTES, K1).

Parameters: ``m`` = 21.60 kg (Table C.1), ``|b_t|`` = 0.3415 m (eq. 7.40), moments of
inertia about the joint axes by the parallel-axis theorem (eq. 7.30-7.31)::

    J_x = J_Torso,x + m |b_t|^2,   J_y = J_Torso,y + m |b_t|^2

plus, because the virtual robot's motors have rotors, the reflected rotor inertia
``n J_m G^2`` of each joint's motor (Tables 5.1, 5.2; deviation D1, K1).  ``mu``: the
joint's viscous friction of the description (App. A.1 / D9) instead of Webots' 1 N m s/rad.

LQG (eq. 7.32-7.35): ``Q_K = 1e-5 I``, ``R_K = 1e-4 I``, ``Q_C = diag(500, 500, 2000,
2000)``, ``R_C = 500 I``, discretised at the control period; reference scaling N_x, N_u
with ``H_r = [I 0]`` (eq. 7.36).  The torque goes to each joint's single motor in current
mode, ``I = tau / (K_T G)``, within the amplifier's current limit (D7).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aaubot.control.lqg import LQG, LQGDesign, is_controllable, is_observable
from aaubot.errors import ConfigError
from aaubot.robot.description import GRAVITY_M_S2, MOTORS, RobotDescription, default_description
from aaubot.robot.joints import Joint

TORSO_JOINTS = (Joint.WAIST_ROLL, Joint.WAIST_PITCH)


@dataclass(frozen=True)
class TorsoModel:
    """Parameters of eq. 7.28 for joints (16, 17)."""

    mass_kg: float
    com_distance_m: float  # |b_t|
    inertia_kg_m2: tuple[float, float]  # about joint 16 (x) and joint 17 (y)
    viscous_nms: tuple[float, float]
    torque_per_ampere_nm: tuple[float, float]  # K_T G
    max_torque_nm: tuple[float, float]

    @classmethod
    def from_config(cls, cfg: dict, desc: RobotDescription | None = None) -> TorsoModel:
        desc = desc or default_description()
        m = float(cfg["mass_kg"])
        b = float(np.linalg.norm(np.asarray(cfg["com_offset_m"], dtype=float)))
        jt = np.asarray(cfg["inertia_kg_m2"], dtype=float)
        if m <= 0 or b <= 0 or np.any(jt <= 0):
            raise ConfigError("control.torso: mass, com_offset_m and inertia must be positive")
        J = [jt[0] + m * b * b, jt[1] + m * b * b]  # eq. 7.30 (x, joint 16), 7.31 (y, joint 17)
        mu, kt, tmax = [], [], []
        for k, j in enumerate(TORSO_JOINTS):
            spec = desc.joint(j)
            if bool(cfg["include_armature"]):
                J[k] += spec.reflected_rotor_inertia_kg_m2
            v = cfg["viscous_friction_nms"]
            mu.append(spec.viscous_friction_nms if v == "description" else float(v))
            motor = MOTORS[spec.motor]
            kt.append(motor.torque_constant_nm_per_a * spec.gear_ratio)
            tmax.append(spec.max_torque_nm)
        return cls(m, b, (J[0], J[1]), (mu[0], mu[1]), (kt[0], kt[1]), (tmax[0], tmax[1]))

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C) of eq. 7.28-7.29."""
        g = self.mass_kg * GRAVITY_M_S2 * self.com_distance_m
        J, mu = self.inertia_kg_m2, self.viscous_nms
        A = np.array([[0, 0, 1, 0], [0, 0, 0, 1],
                      [g / J[0], 0, -mu[0] / J[0], 0], [0, g / J[1], 0, -mu[1] / J[1]]])
        B = np.array([[0, 0], [0, 0], [1 / J[0], 0], [0, 1 / J[1]]])
        C = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
        return A, B, C


class TorsoController:
    """LQG of eq. 7.32-7.36 on (theta_16, theta_17); state: the Kalman estimate."""

    def __init__(self, cfg: dict, period_s: float, desc: RobotDescription | None = None):
        self.model = TorsoModel.from_config(cfg, desc)
        A, B, C = self.model.state_space()
        q = np.asarray(cfg["q_cost"], dtype=float)
        if q.shape != (4,):
            raise ConfigError("control.torso.q_cost needs 4 weights (eq. 7.34)")
        self.design = LQGDesign.design(
            A, B, C, period_s, Qc=np.diag(q), Rc=float(cfg["r_cost"]) * np.eye(2),
            Qk=np.diag(np.broadcast_to(np.asarray(cfg["q_kalman"], dtype=float), (4,))),
            Rk=float(cfg["r_kalman"]) * np.eye(2),
            Hr=np.hstack([np.eye(2), np.zeros((2, 2))]))
        if not (is_controllable(self.design.Phi, self.design.Gamma)
                and is_observable(self.design.Phi, self.design.H)):
            raise ConfigError("torso model is not controllable/observable")
        self.lqg = LQG(self.design)
        self._tmax = np.array(self.model.max_torque_nm)
        self._kt = np.array(self.model.torque_per_ampere_nm)
        self.idx = np.array([j.index for j in TORSO_JOINTS])
        self.reset()

    def reset(self) -> None:
        self.lqg.reset()
        self.torque_nm = np.zeros(2)

    def update(self, theta_meas_rad: np.ndarray, theta_ref_rad: np.ndarray) -> np.ndarray:
        """Measured and reference (theta_16, theta_17) -> motor currents (A) of the two joints."""
        tau = self.lqg.update(theta_meas_rad, theta_ref_rad, -self._tmax, self._tmax)
        self.torque_nm = tau
        return tau / self._kt


__all__ = ["TORSO_JOINTS", "TorsoController", "TorsoModel"]
