"""The reference the control loop tracks: joint angles, ZMP and support phase per tick.

A :class:`Trajectory` is sampled at the control period.  Its horizontal quantities (ZMP,
GCoM) are in the *robot frame*: the ground frame whose origin is the left sole frame
(toe joint on the floor, seed 2.1) in the start pose, x forward, y left, z up -- the
frame the virtual robot is placed in (``SimConfig.support = "left"``) and the frame the
body-state estimator's leg odometry starts from.  Gait plans use their own ground frame
(:mod:`aaubot.gait.geometry`); :meth:`Trajectory.from_arrays` moves them over by the
offset that puts the plan's start GCoM over the kinematic model's start CoM.

Test references that need no gait planner: :func:`standing` and :func:`weight_shift`
(closed-form IK of a pelvis that moves sideways over the left foot and back).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from aaubot.dynamics.phases import SupportPhase
from aaubot.errors import ConfigError
from aaubot.kinematics.batch import BatchKinematics
from aaubot.kinematics.ik import InverseKinematics
from aaubot.robot.description import RobotDescription, default_description
from aaubot.robot.joints import N_JOINTS

PHASES = tuple(SupportPhase)


@dataclass(frozen=True)
class ReferenceSample:
    """One tick of the reference (robot frame, SI)."""

    index: int
    time_s: float
    q_rad: np.ndarray  # (19,)
    qd_rad_s: np.ndarray  # (19,)
    zmp_m: np.ndarray  # (2,)
    gcom_m: np.ndarray  # (2,)
    phase: SupportPhase


@dataclass(frozen=True)
class Trajectory:
    """Joint angles, their rates, ZMP and GCoM reference and phase, every ``period_s``."""

    period_s: float
    q_rad: np.ndarray  # (N, 19) seed order
    qd_rad_s: np.ndarray  # (N, 19)
    zmp_m: np.ndarray  # (N, 2) robot frame
    gcom_m: np.ndarray  # (N, 2) robot frame
    phase_index: np.ndarray  # (N,) seed index n of q_n (SupportPhase value)
    name: str = "reference"
    notes: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.q_rad)
        if n < 1 or self.q_rad.shape != (n, N_JOINTS):
            raise ConfigError(f"trajectory {self.name}: q must be (N, {N_JOINTS}), got "
                              f"{self.q_rad.shape}")
        for name, shape in (("qd_rad_s", (n, N_JOINTS)), ("zmp_m", (n, 2)), ("gcom_m", (n, 2)),
                            ("phase_index", (n,))):
            if np.shape(getattr(self, name)) != shape:
                raise ConfigError(f"trajectory {self.name}: {name} must have shape {shape}")
        if not np.all(np.isfinite(self.q_rad)):
            raise ConfigError(f"trajectory {self.name}: joint angles contain NaN/inf")
        if not self.period_s > 0:
            raise ConfigError(f"trajectory {self.name}: period must be > 0")

    @property
    def n(self) -> int:
        return len(self.q_rad)

    @property
    def duration_s(self) -> float:
        return (self.n - 1) * self.period_s

    @property
    def time_s(self) -> np.ndarray:
        return np.arange(self.n) * self.period_s

    def phase(self, k: int) -> SupportPhase:
        return SupportPhase(int(self.phase_index[min(max(k, 0), self.n - 1)]))

    def sample(self, k: int) -> ReferenceSample:
        """Tick ``k`` (held at the last sample after the end)."""
        i = min(max(int(k), 0), self.n - 1)
        qd = self.qd_rad_s[i] if k < self.n else np.zeros(N_JOINTS)
        return ReferenceSample(int(k), k * self.period_s, self.q_rad[i], qd, self.zmp_m[i],
                               self.gcom_m[i], SupportPhase(int(self.phase_index[i])))

    def touchdown_ticks(self) -> np.ndarray:
        """Ticks where a single support ends in a double support (a step lands)."""
        ph = [SupportPhase(int(v)) for v in self.phase_index]
        return np.array([k for k in range(1, self.n)
                         if not ph[k - 1].is_double_support and ph[k].is_double_support],
                        dtype=int)

    @classmethod
    def from_arrays(cls, period_s: float, q_rad: np.ndarray, zmp_m: np.ndarray | None = None,
                    gcom_m: np.ndarray | None = None, phases=None, name: str = "reference",
                    notes: dict | None = None, frame: str = "plan",
                    desc: RobotDescription | None = None) -> Trajectory:
        """Build from sampled arrays.  ``frame='plan'``: ``zmp_m``/``gcom_m`` are in a
        planner's ground frame and are shifted into the robot frame; ``'robot'``: already
        there.  Missing GCoM/ZMP are computed from the kinematics (GCoM, eq. 2.1; ZMP =
        GCoM, the static-gait assumption of seed 7.3.3).  ``qd`` is the central
        difference of ``q``."""
        q = np.asarray(q_rad, dtype=float)
        n = len(q)
        if q.ndim != 2 or q.shape[1] != N_JOINTS or n < 1:
            raise ConfigError(f"trajectory {name}: q must be (N, {N_JOINTS}), got {q.shape}")
        bk = BatchKinematics(desc or default_description())
        com0 = bk.on_support(q[:1], "left").com_m[0, :2]
        if gcom_m is None:
            gcom = bk.on_support(q, "left").com_m[:, :2]
            frame_gcom = "robot"
        else:
            gcom = np.asarray(gcom_m, dtype=float)[:, :2]
            frame_gcom = frame
        offset = com0 - gcom[0] if frame_gcom == "plan" else np.zeros(2)
        gcom = gcom + offset
        if zmp_m is None:
            zmp = gcom.copy()
        else:
            zmp = np.asarray(zmp_m, dtype=float)[:, :2] + (offset if frame == "plan" else 0.0)
        qd = np.gradient(q, period_s, axis=0) if n > 1 else np.zeros_like(q)
        if phases is None:
            idx = np.full(n, SupportPhase.DSP_L.value)
        else:
            idx = np.array([SupportPhase.parse(p).value for p in phases], dtype=int)
        nt = dict(notes or {})
        nt["plan_to_robot_offset_m"] = offset.tolist()
        return cls(period_s, q, qd, zmp, gcom, idx, name, nt)


def standing(seconds: float, q0_rad: np.ndarray | None = None, period_s: float = 0.004,
             phase: SupportPhase = SupportPhase.DSP_L) -> Trajectory:
    """Hold ``q0`` (default: the zero pose) for ``seconds``."""
    n = int(round(seconds / period_s)) + 1
    q0 = np.zeros(N_JOINTS) if q0_rad is None else np.asarray(q0_rad, dtype=float)
    return Trajectory.from_arrays(period_s, np.tile(q0, (n, 1)), phases=[phase] * n,
                                  name="standing", frame="robot")


def weight_shift(shift_m: float = 0.06, seconds: float = 6.0, ramp_s: float = 2.0,
                 lower_m: float = 0.006, period_s: float = 0.004,
                 desc: RobotDescription | None = None) -> Trajectory:
    """A pelvis ``lower_m`` below the zero pose (knees off their straight singularity)
    that moves ``shift_m`` toward the left foot in ``ramp_s`` (cosine ramp), holds, and
    comes back by the end, both soles flat where the zero pose puts them (closed-form IK,
    seed 5.7)."""
    desc = desc or default_description()
    bk, ik = BatchKinematics(desc), InverseKinematics(desc)
    zero = bk.on_support(np.zeros((1, N_JOINTS)), "left")
    pelvis0 = zero.link_position_m[0, 0]
    n = int(round(seconds / period_s)) + 1
    t = np.arange(n) * period_s
    up = 0.5 * (1 - np.cos(np.pi * np.clip(t / ramp_s, 0, 1)))
    down = 0.5 * (1 - np.cos(np.pi * np.clip((seconds - t) / ramp_s, 0, 1)))
    s = np.minimum(up, down)
    pp = np.tile(pelvis0, (n, 1))
    pp[:, 1] += shift_m * s
    pp[:, 2] -= lower_m
    R = np.broadcast_to(np.eye(3), (n, 3, 3))
    res = ik.solve(pp, R, zero.sole_position_m["right"][0], np.eye(3),
                   zero.sole_position_m["left"][0], np.eye(3), check=True)
    return Trajectory.from_arrays(period_s, res.q_rad, phases=[SupportPhase.DSP_L] * n,
                                  name="weight-shift", frame="robot", desc=desc)


def step_test(joint: int, step_rad: float, seconds: float = 10.0, t_step_s: float = 2.0,
              q0_rad: np.ndarray | None = None, period_s: float = 0.004) -> Trajectory:
    """Stand in ``q0`` (default: zero pose) and step one joint by ``step_rad`` at
    ``t_step_s`` (the seed's tests: 5 deg on ankle roll theta_2 and on the arm theta_19,
    Fig. 7.7, B.4)."""
    from aaubot.robot.joints import Joint

    j = Joint.parse(joint)
    n = int(round(seconds / period_s)) + 1
    q0 = np.zeros(N_JOINTS) if q0_rad is None else np.asarray(q0_rad, dtype=float)
    q = np.tile(q0, (n, 1))
    q[int(round(t_step_s / period_s)):, j.index] += step_rad
    tr = Trajectory.from_arrays(period_s, q, phases=[SupportPhase.DSP_L] * n,
                                name=f"step {j.joint_name} {np.degrees(step_rad):g} deg",
                                frame="robot")
    # a step has no rate: the reference's qd is zero (no feed-forward spike)
    return Trajectory(period_s, tr.q_rad, np.zeros_like(tr.q_rad), tr.zmp_m, tr.gcom_m,
                      tr.phase_index, tr.name, tr.notes)


def sway_step(step_rad: float, seconds: float = 10.0, t_step_s: float = 2.0,
              period_s: float = 0.004) -> Trajectory:
    """The ankle-roll step made possible with both feet on the floor: at ``t_step_s`` both
    legs lean sideways as a parallelogram -- theta_2 = +step (the seed's ankle-roll step,
    Fig. 7.7a / B.4a), theta_5 = -step, theta_10 = +step, theta_13 = -step -- so that both
    soles stay flat where they are (forward kinematics, checked in the tests)."""
    from aaubot.robot.joints import Joint

    n = int(round(seconds / period_s)) + 1
    q = np.zeros((n, N_JOINTS))
    k = int(round(t_step_s / period_s))
    for j, sign in ((Joint.RIGHT_ANKLE_ROLL, 1), (Joint.RIGHT_HIP_ROLL, -1),
                    (Joint.LEFT_HIP_ROLL, 1), (Joint.LEFT_ANKLE_ROLL, -1)):
        q[k:, j.index] = sign * step_rad
    tr = Trajectory.from_arrays(period_s, q, phases=[SupportPhase.DSP_L] * n,
                                name=f"sway {np.degrees(step_rad):g} deg", frame="robot")
    return Trajectory(period_s, tr.q_rad, np.zeros_like(tr.q_rad), tr.zmp_m, tr.gcom_m,
                      tr.phase_index, tr.name, tr.notes)


__all__ = ["PHASES", "ReferenceSample", "Trajectory", "standing", "step_test", "sway_step",
           "weight_shift"]
