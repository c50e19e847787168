"""The gait's frames and lengths, and every conversion between them (one place).

Seed frame (seed 2.1, 6.3): per step, origin at the toe joint of the *stance* (front)
foot on the ground, x forward, z up; the seed writes the right foot's step, so the swing
foot is at negative y.  A left step is the mirror image (y -> -y, yaw and roll negated,
right <-> left).  :class:`StepFrame` maps seed-frame values to the plan's world frame.

World frame of a plan: the ground under the midpoint of the two toe joints in the start
pose, x forward, y left, z up.  Every CSV, plot and polygon is in that frame.

Lengths (from the robot description, Table 5.4):
  l_at = 0.113 m  ankle to toe joint along x (a_2),    l_an = 0.122 m ankle height (a_2),
  y_mid = 0.14 m  pelvis centre to a hip yaw joint (a_8 / 2),
  waist = 0.150 m waist roll/pitch centre above the pelvis origin (a_15 + a_16).
"The torso" of eq. 6.12-6.21 / F.5-F.14 is the waist joint centre (seed 6.3.5: "designed
for the waist and not the hip"); deviation G3.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from aaubot.kinematics.rotations import rot_x, rot_y, rot_z
from aaubot.robot.description import RobotDescription, default_description


@dataclass(frozen=True)
class GaitGeometry:
    """Lengths of the robot the gait equations use (m)."""

    l_at_m: float  # ankle -> toe joint, x (seed l_at)
    l_an_m: float  # ankle height above the sole (seed l_an)
    y_mid_m: float  # pelvis centre -> hip yaw joint (seed y_mid)
    waist_in_pelvis_m: np.ndarray  # waist roll/pitch centre in the pelvis frame
    hip_pitch_height_m: float  # zero pose hip roll/pitch centre above the sole
    sole_heel_m: float  # heel behind the toe joint (positive)
    sole_half_width_m: float
    toe_length_m: float

    @classmethod
    def of(cls, desc: RobotDescription | None = None) -> GaitGeometry:
        desc = desc or default_description()
        toe = np.array(desc.foot.toe_joint_m)
        hip_yaw = np.array(desc.link("right_hip_yaw_link").joint_origin_m)
        waist = (np.array(desc.link("waist_yaw_link").joint_origin_m)
                 + np.array(desc.link("waist_pitch_link").joint_origin_m))
        leg = (np.linalg.norm(desc.link("right_shin").joint_origin_m)
               + np.linalg.norm(desc.link("right_ankle_cross").joint_origin_m))
        return cls(l_at_m=float(toe[0]), l_an_m=float(-toe[2]), y_mid_m=float(-hip_yaw[1]),
                   waist_in_pelvis_m=waist, hip_pitch_height_m=float(leg - toe[2]),
                   sole_heel_m=float(toe[0] - desc.foot.heel_x_m),
                   sole_half_width_m=desc.foot.sole_width_m / 2,
                   toe_length_m=desc.foot.toe_length_m)


@cache
def default_geometry() -> GaitGeometry:
    return GaitGeometry.of()


@dataclass(frozen=True)
class StepFrame:
    """Seed step frame -> world: origin (stance toe, world xy) and mirror (+1 right step,
    -1 left step).  All conversions of positions, slopes and angles go through here."""

    origin_x_m: float
    origin_y_m: float
    mirror: int  # +1: the seed's right-foot step; -1: its mirror image (left foot swings)

    def x(self, v):
        return self.origin_x_m + np.asarray(v, dtype=float)

    def y(self, v):
        return self.origin_y_m + self.mirror * np.asarray(v, dtype=float)

    def dy(self, v):
        """Slope (or any y difference) of a seed-frame y value."""
        return None if v is None else self.mirror * np.asarray(v, dtype=float)

    def yaw(self, v):
        """Rotations about z and x change sign in the mirror image (roll too)."""
        return None if v is None else self.mirror * np.asarray(v, dtype=float)

    roll = yaw

    @property
    def swing(self) -> str:
        return "right" if self.mirror > 0 else "left"

    @property
    def stance(self) -> str:
        return "left" if self.mirror > 0 else "right"


@dataclass(frozen=True)
class WalkStep:
    """One step of a walk: its kind (``start`` / ``regular`` / ``stop``), knot times t1 (the
    double support begins) .. t4 (touchdown), the step frame at the stance toe, and the swing
    ankle's x in that frame at lift-off (``x_start_m``) and touchdown (``x_end_m``)."""

    kind: str
    times_s: tuple
    frame: StepFrame
    travel_m: object
    x_start_m: object
    x_end_m: object


class WalkSteps:
    """The step sequence every gait generator walks (seed 6.3.6): a start half step (the
    right foot), ``steps`` full steps, a stop half step; start and stop last
    ``start_time_factor`` x T_step; each step is T_DSP double support, then single support
    with the swing foot highest at T_max.  The swing foot travels l_step, from half a step
    behind the stance toe to half a step ahead (G2).  Iterating yields :class:`WalkStep`;
    after each, the swing toe has moved (``toe_x_m``) and the clock (``end_s``) is at its
    touchdown.  ``zero`` carries the candidates' batch shape."""

    def __init__(self, steps: int, start_s: float, step_time_s: float, dsp_time_s: float,
                 max_time_s: float, start_time_factor: float, step_length_m, half_width_m,
                 l_at_m: float, zero=0.0):
        self.kinds = ["start"] + ["regular"] * steps + ["stop"]
        self._T, self._T_dsp, self._T_max = step_time_s, dsp_time_s, max_time_s
        self._f_start = start_time_factor
        self._L, self._half_w, self._l_at, self._zero = step_length_m, half_width_m, l_at_m, zero
        self.toe_x_m = {"right": zero, "left": zero}
        self.end_s = start_s

    @property
    def last_swing(self) -> str:
        return "right" if (len(self.kinds) - 1) % 2 == 0 else "left"

    def __iter__(self):
        L, T = self._L, self._T
        for k, kind in enumerate(self.kinds):
            mirror = 1 if k % 2 == 0 else -1  # the right foot swings first
            dur = T * (self._f_start if kind != "regular" else 1.0)
            scale = dur / T
            t = self.end_s
            times = (t, t + self._T_dsp * scale, t + self._T_max * scale, t + dur)
            stance = "left" if mirror > 0 else "right"
            frame = StepFrame(self.toe_x_m[stance],
                              self._half_w if stance == "left" else -self._half_w, mirror)
            travel = 0.5 * L if kind != "regular" else L
            xs = -self._l_at - (self._zero if kind == "start" else 0.5 * L)
            yield WalkStep(kind, times, frame, travel, xs, xs + travel)
            self.toe_x_m[frame.swing] = frame.origin_x_m + xs + travel + self._l_at
            self.end_s = times[3]


def sole_from_ankle(ankle_m: np.ndarray, foot_pitch_rad: np.ndarray,
                    geo: GaitGeometry | None = None) -> np.ndarray:
    """Toe-joint (sole frame) position from the ankle position and the foot pitch:
    sole = ankle + R_y(pitch) (l_at, 0, -l_an)."""
    geo = geo or default_geometry()
    R = rot_y(foot_pitch_rad)
    return ankle_m + np.einsum("...ij,j->...i", R, [geo.l_at_m, 0.0, -geo.l_an_m])


def ankle_from_sole(sole_m: np.ndarray, foot_pitch_rad: np.ndarray,
                    geo: GaitGeometry | None = None) -> np.ndarray:
    """Inverse of :func:`sole_from_ankle` (e.g. a foot rolling on its toe, eq. F.2-F.3)."""
    geo = geo or default_geometry()
    R = rot_y(foot_pitch_rad)
    return sole_m - np.einsum("...ij,j->...i", R, [geo.l_at_m, 0.0, -geo.l_an_m])


def pelvis_rotation(yaw_rad, pitch_rad, roll_rad) -> np.ndarray:
    """World pelvis (or torso) orientation R = R_z(yaw) R_y(pitch) R_x(roll)."""
    return rot_z(yaw_rad) @ rot_y(pitch_rad) @ rot_x(roll_rad)


def pelvis_from_waist(waist_m: np.ndarray, pelvis_rot: np.ndarray,
                      geo: GaitGeometry | None = None) -> np.ndarray:
    """Pelvis-frame origin from the waist joint centre: p = w - R_pelvis w_local."""
    geo = geo or default_geometry()
    return waist_m - np.einsum("...ij,j->...i", pelvis_rot, geo.waist_in_pelvis_m)


__all__ = ["GaitGeometry", "StepFrame", "WalkStep", "WalkSteps", "ankle_from_sole",
           "default_geometry", "pelvis_from_waist", "pelvis_rotation", "sole_from_ankle"]
