"""Control strategy B (seed 7.3, Fig. 7.2): EPOS position loops for the posture, torso LQG
on the waist roll/pitch joints under a ZMP PI outer loop, FTS observers.

Per tick::

    body  = body-state estimate (IMU + FK + leg odometry)        estimation.py
    zmp   = ZMP from the two FTS (eq. 7.43-7.45)                  zmp_estimator.py
    phase = phase observer (eq. 7.42)                             phase_observer.py
    d16, d17 = ZMP PI (Fig. 7.17, eq. 7.39-7.41)                  zmp_pi.py
    q_cmd = q_ref + (d16, d17 on joints 16, 17)
    joints 16, 17: torso LQG (eq. 7.24-7.36) -> current mode      torso.py
    the other joints: amplifier position loops, load sharing      posture.py

With the torso controller disabled, joints 16 and 17 run in the posture mode as well
(their references still carry the ZMP PI's offsets).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aaubot.control.estimation import BodyState, BodyStateEstimator
from aaubot.control.loop import Proposal
from aaubot.control.phase_observer import PhaseObserver, PhaseObserverConfig
from aaubot.control.posture import MOTOR_JOINT, PostureConfig, PostureController
from aaubot.control.reference import ReferenceSample, Trajectory
from aaubot.control.torso import TORSO_JOINTS, TorsoController
from aaubot.control.zmp_estimator import ZmpEstimate, ZmpEstimator, ZmpEstimatorConfig
from aaubot.control.zmp_pi import ZmpPIConfig, ZmpPIController
from aaubot.dynamics.phases import SupportPhase
from aaubot.robot.description import RobotDescription, default_description
from aaubot.robot.joints import Joint
from aaubot.robotio.interface import AmplifierMode, SensorSnapshot

ROLL, PITCH = Joint.WAIST_ROLL.index, Joint.WAIST_PITCH.index
TORSO_MOTORS = np.array([k for k, j in enumerate(MOTOR_JOINT) if j in (ROLL, PITCH)])


@dataclass
class Diagnostics:
    """What the last tick computed besides the command (for logs and plots)."""

    body: BodyState | None = None
    zmp: ZmpEstimate | None = None
    phase: SupportPhase = SupportPhase.DSP_L
    q_cmd_rad: np.ndarray | None = None
    torso_offset_rad: tuple[float, float] = (0.0, 0.0)
    torso_torque_nm: np.ndarray | None = None


class StrategyB:
    """The strategy-B controller (module docstring); explicit state, :meth:`reset`."""

    name = "B"

    def __init__(self, cfg: dict, desc: RobotDescription | None = None):
        self.desc = desc or default_description()
        self.period_s = float(cfg["loop"]["period_s"])
        self.estimator = BodyStateEstimator(self.desc if desc is not None else None)
        self.zmp_estimator = ZmpEstimator(ZmpEstimatorConfig.from_dict(cfg["zmp_estimator"]),
                                          self.estimator.foot_mass_kg)
        self.phase_observer = PhaseObserver(PhaseObserverConfig.from_dict(cfg["phase_observer"]))
        self.posture = PostureController(PostureConfig.from_dict(cfg["posture"],
                                                                 cfg["load_sharing"]),
                                         self.period_s)
        self.torso = TorsoController(cfg["torso"], self.period_s, self.desc) \
            if cfg["torso"]["enabled"] else None
        self.zmp_pi = ZmpPIController(ZmpPIConfig.from_dict(cfg["zmp_pi"], cfg["torso"],
                                                            self.desc),
                                      self.period_s, self.desc) if cfg["zmp_pi"]["enabled"] \
            else None
        self._engage = (float(cfg["zmp_pi"]["engage_after_s"]),
                        max(float(cfg["zmp_pi"]["engage_ramp_s"]), 1e-9))
        self.proposal = Proposal()
        self.diag = Diagnostics()
        self._torso_idx = np.array([j.index for j in TORSO_JOINTS])

    def reset(self, reference: Trajectory) -> None:
        q0 = reference.q_rad[0]
        self.estimator.reset(q0)
        self.zmp_estimator.reset()
        self.phase_observer.reset(reference.phase(0))
        self.posture.reset()
        if self.torso is not None:
            self.torso.reset()
        if self.zmp_pi is not None:
            self.zmp_pi.reset()
        self.diag = Diagnostics(phase=reference.phase(0))

    def update(self, snap: SensorSnapshot, ref: ReferenceSample) -> Proposal:
        body = self.estimator.update(snap)
        zmp = self.zmp_estimator.update(snap, body)
        phase = self.phase_observer.update(body)
        q_cmd = ref.q_rad.copy()
        offset = (0.0, 0.0)
        if self.zmp_pi is not None:
            t0, ramp = self._engage
            gain = min(1.0, max(0.0, (ref.time_s - t0) / ramp))
            if gain > 0.0:
                offset = self.zmp_pi.update(ref.zmp_m, zmp.zmp_m, body.torso_yaw_rad,
                                            ref.q_rad[ROLL], ref.q_rad[PITCH], gain)
            q_cmd[ROLL] += offset[0]
            q_cmd[PITCH] += offset[1]
        p = self.proposal
        self.posture.update(q_cmd, ref.qd_rad_s, snap.joint_position_rad,
                            snap.motor_current_a, p.mode, p.position_rad, p.velocity_rad_s,
                            p.current_a)
        tau = None
        if self.torso is not None:
            idx = self._torso_idx
            meas = snap.joint_position_rad[idx]
            if math.isfinite(meas[0] + meas[1]):  # both encoders read
                current = self.torso.update(meas, q_cmd[idx])
                p.mode[TORSO_MOTORS] = int(AmplifierMode.CURRENT)
                p.current_a[TORSO_MOTORS] = current
                tau = self.torso.torque_nm
        self.diag = Diagnostics(body, zmp, phase, q_cmd, offset, tau)
        return p


__all__ = ["Diagnostics", "StrategyB"]
