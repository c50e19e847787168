"""Body-state estimation from one sensor snapshot: pelvis orientation, foot and sensor poses.

What the ZMP estimator and the phase observer need that no sensor gives directly:

* the pelvis orientation in the world, ``R_wp = R_wt R_pt^T``: the IMU gives the torso's
  orientation ``R_wt`` (the IMU frame has the torso's axes, deviation D6), the waist joint
  encoders give the torso in the pelvis ``R_pt`` (forward kinematics, seed 5.4);
* the poses of both soles, both FTS frames and both foot CoMs in the pelvis frame, by
  forward kinematics of the measured joint angles (Pinocchio on the generated URDF);
* the pelvis position by *leg odometry*: the anchor foot (the one carrying more weight, by
  the FTS, with hysteresis) is taken to lie flat on the ground where it was when it became
  the anchor; at the start the left sole is at the robot-frame origin and the right one
  where the start pose puts it (:mod:`aaubot.control.reference`).

The toes are passive and carry no encoder: a snapshot reports NaN for joints 1 and 14.
Then the toe angle is inferred from the foot pitch as ``theta_toe = -max(pitch, 0)`` for a
loaded foot (toe plate flat on the floor while the heel is lifted, deviation D4 sign) and 0
otherwise (the spring returns an unloaded toe, D8); deviation K6.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from aaubot.kinematics.model import RobotModel, default_model
from aaubot.robot.description import RobotDescription
from aaubot.robot.joints import Joint
from aaubot.robotio.interface import SensorSnapshot

SIDES = ("right", "left")
TOE_JOINT = {"right": Joint.RIGHT_TOE, "left": Joint.LEFT_TOE}


def quat_to_matrix(wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = wxyz.tolist()
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def matrix_to_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) with R = R_z(yaw) R_y(pitch) R_x(roll)."""
    pitch = float(np.arcsin(np.clip(-R[2, 0], -1.0, 1.0)))
    return float(np.arctan2(R[2, 1], R[2, 2])), pitch, float(np.arctan2(R[1, 0], R[0, 0]))


@dataclass(frozen=True)
class FootState:
    """One foot in the robot frame (SI)."""

    sole_position_m: np.ndarray  # (3,) sole frame origin (toe joint on the sole plane)
    rotation: np.ndarray  # (3, 3) foot axes in the world
    fts_position_m: np.ndarray  # (3,) FTS frame origin
    com_position_m: np.ndarray  # (3,) CoM of foot + toe (below the sensor)
    pitch_rad: float  # O_xlp of eq. 7.42: rotation about y, positive toe down
    toe_rad: float  # measured or inferred toe angle (joint 1 / 14)
    fz_n: float  # FTS normal force, world z, foot-on-leg (+ when standing)


@dataclass(frozen=True)
class BodyState:
    """Estimated body state of one tick."""

    pelvis_rotation: np.ndarray  # (3, 3) world <- pelvis
    pelvis_position_m: np.ndarray  # (3,)
    torso_rotation: np.ndarray  # (3, 3) world <- torso (the IMU)
    feet: dict[str, FootState]
    anchor: str  # foot the odometry stands on

    @property
    def torso_yaw_rad(self) -> float:
        return float(np.arctan2(self.torso_rotation[1, 0], self.torso_rotation[0, 0]))


class BodyStateEstimator:
    """Pelvis orientation from IMU + waist FK, feet by FK, pelvis position by leg odometry.

    ``anchor_ratio``: the other foot becomes the anchor when its F_z exceeds this fraction
    of the total (hysteresis around 1/2)."""

    def __init__(self, desc: RobotDescription | None = None, anchor_ratio: float = 0.65):
        self.model: RobotModel = default_model() if desc is None else RobotModel(desc)
        self.desc = self.model.desc
        self.anchor_ratio = float(anchor_ratio)
        m = self.model.model
        self._data = m.createData()
        self._q = pin.neutral(m)
        self._frame = {n: int(m.getFrameId(n)) for n in
                       ("right_sole", "left_sole", "torso", "right_foot", "left_foot")}
        self._tick_frames = [self._frame[n] for n in ("torso", "right_foot", "left_foot")]
        fts = {s.link: np.array(s.position_m, dtype=float) for s in self.desc.sensors
               if s.name.endswith("_fts")}
        self._fts_local = {side: fts[f"{side}_foot"] for side in SIDES}
        foot = self.desc.link("right_foot").inertial
        toe = self.desc.link("right_toe_link")
        self.foot_mass_kg = foot.mass_kg + toe.inertial.mass_kg
        com_r = (np.array(foot.com_m) * foot.mass_kg
                 + np.array(toe.joint_origin_m) * toe.inertial.mass_kg) / self.foot_mass_kg
        self._com_local = {"right": com_r, "left": com_r * np.array([1.0, -1.0, 1.0])}
        toe_local = np.array(self.desc.foot.toe_joint_m, dtype=float)
        self._points_local = {
            side: np.column_stack([toe_local, self._fts_local[side], self._com_local[side]])
            for side in SIDES}
        self.reset()

    def reset(self, q0_rad: np.ndarray | None = None) -> None:
        """Start: left sole at the robot-frame origin, right sole where ``q0`` puts it."""
        q0 = np.zeros(len(Joint)) if q0_rad is None else np.asarray(q0_rad, dtype=float)
        self._set_q(np.nan_to_num(q0))
        pin.framesForwardKinematics(self.model.model, self._data, self._q)
        left = self._data.oMf[self._frame["left_sole"]]
        right = self._data.oMf[self._frame["right_sole"]]
        # Right sole relative to the left one with the left sole's axes as the world's.
        self._anchor = "left"
        self._anchor_pos = np.zeros(3)
        self._initial_right = left.rotation.T @ (right.translation - left.translation)
        self._last: BodyState | None = None

    def _set_q(self, q19: np.ndarray) -> None:
        self._q[self.model.q_index] = q19

    def update(self, snap: SensorSnapshot) -> BodyState:
        q = snap.joint_position_rad
        toe_r, toe_l = float(q[Joint.RIGHT_TOE.index]), float(q[Joint.LEFT_TOE.index])
        self._q[self.model.q_index] = np.where(np.isfinite(q), q, 0.0)
        m, data = self.model.model, self._data
        pin.forwardKinematics(m, data, self._q)
        for f in self._tick_frames:  # only the frames read below (same product per frame)
            pin.updateFramePlacement(m, data, f)
        oMf = data.oMf
        R_pt = oMf[self._frame["torso"]].rotation
        R_wt = quat_to_matrix(snap.imu.orientation_wxyz)
        R_wp = R_wt @ R_pt.T
        fr, fl = oMf[self._frame["right_foot"]], oMf[self._frame["left_foot"]]
        R_pr, R_pl = fr.rotation, fl.rotation
        # columns: sole origin (toe joint), FTS origin, foot CoM -- in the pelvis frame
        P_r = fr.translation[:, None] + R_pr @ self._points_local["right"]
        P_l = fl.translation[:, None] + R_pl @ self._points_local["left"]
        R_wr, R_wl = R_wp @ R_pr, R_wp @ R_pl
        fz_r = float(R_wr[2] @ snap.fts_right.force_n)  # foot-on-leg normal force, world z
        fz_l = float(R_wl[2] @ snap.fts_left.force_n)
        total = fz_r + fz_l
        # Anchor foot with hysteresis; a new anchor's position comes from the old estimate.
        if self._last is not None and total > 1.0:
            other, f_other = ("right", fz_r) if self._anchor == "left" else ("left", fz_l)
            if f_other > self.anchor_ratio * total:
                p = self._last.feet[other].sole_position_m.copy()
                p[2] = 0.0
                self._anchor, self._anchor_pos = other, p
        P = np.concatenate((P_r, P_l), axis=1)
        a_col = 0 if self._anchor == "right" else 3
        p_wp = self._anchor_pos - R_wp @ P[:, a_col]
        W = R_wp @ P + p_wp[:, None]
        feet = {}
        for side, R_wf, c, fz, toe in (("right", R_wr, 0, fz_r, toe_r),
                                       ("left", R_wl, 3, fz_l, toe_l)):
            pitch = math.asin(max(-1.0, min(1.0, -float(R_wf[2, 0]))))
            if toe != toe:  # NaN: no toe sensor -> inferred (module docstring)
                toe = -max(pitch, 0.0) if fz > 0.1 * max(total, 1.0) else 0.0
            feet[side] = FootState(W[:, c], R_wf, W[:, c + 1], W[:, c + 2], pitch, toe, fz)
        state = BodyState(R_wp, p_wp, R_wp @ R_pt, feet, self._anchor)
        self._last = state
        return state

    @property
    def initial_right_sole_m(self) -> np.ndarray:
        return self._initial_right.copy()


__all__ = ["BodyState", "BodyStateEstimator", "FootState", "matrix_to_rpy", "quat_to_matrix"]
