"""Ground truth of a walk on the virtual robot: true support phase, support polygon, fall.

Only the simulator knows these; the controllers never see them.

* **True phase** (the reference for the phase observer): from the floor contacts of each
  foot (:meth:`VirtualRobot.contact_forces`).  A foot is *loaded* when the floor pushes it
  with more than ``support_force_n``; it stands *on its toe* when every contact point lies
  ahead of its toe joint (toe plate only), *on its heel* when every point lies within 3 cm
  of the heel; the rear foot is the one whose toe joint has the smaller x (2 cm margin,
  held while side by side).  The phase names follow eq. 5.35 / 7.42 with the project's
  rear-foot convention (:mod:`aaubot.control.phase_observer`).
* **Support polygon** of a phase at the true foot poses (:mod:`aaubot.kinematics.support`)
  and the stability margin of the true ZMP in it (eq. 6.1-6.3).
* **Fall**: the pelvis below ``fall_min_base_height_m`` or the torso's z axis more than
  ``fall_max_torso_tilt_deg`` from vertical.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aaubot.dynamics.phases import SupportPhase
from aaubot.kinematics.support import stability_margin, support_polygon
from aaubot.robot.joints import Joint
from aaubot.sim import mjkernel

TOE = {"right": Joint.RIGHT_TOE, "left": Joint.LEFT_TOE}


@dataclass(frozen=True)
class TruthSample:
    time_s: float
    zmp_m: np.ndarray | None  # (2,)
    com_m: np.ndarray  # (3,)
    base_height_m: float
    torso_tilt_rad: float
    phase: SupportPhase
    sole_pose: dict  # side -> (position (3,), rotation (3, 3))
    toe_rad: dict  # side -> float
    fz_n: dict  # side -> float
    q_rad: np.ndarray  # (19,)


class TruthObserver:
    """Reads the simulator every tick; keeps the rear-foot hysteresis of the true phase."""

    def __init__(self, robot, support_force_n: float = 30.0, initial: SupportPhase =
                 SupportPhase.DSP_L):
        self.robot = robot
        self.support_force_n = float(support_force_n)
        idx = robot.index
        names = [lk.name for lk in robot.desc.links]
        self._foot_body = {s: int(idx.link_body[names.index(f"{s}_foot")]) for s in TOE}
        self._torso_body = int(idx.link_body[names.index("torso")])
        self._heel_x = robot.desc.foot.heel_x_m - robot.desc.foot.toe_joint_m[0]
        # what one sample reads of MjData (the GroundTruth fields it uses, no more)
        self._toe_anchor = {s: int(robot.model.body_jntadr[idx.joint_body[TOE[s].index]])
                            for s in TOE}
        self._toe_q = {s: int(idx.qpos[TOE[s].index]) for s in TOE}
        self._qadr = np.asarray(idx.qpos)
        self._base_z = (idx.base_qpos + 2) if idx.base_qpos is not None else None
        self._pelvis = int(idx.link_body[0])
        self._feet_out = np.zeros((4, 4))
        self.reset(initial)

    def reset(self, initial: SupportPhase = SupportPhase.DSP_L) -> None:
        self.phase = SupportPhase.parse(initial)
        self._rear = self.phase.side

    def sample(self) -> TruthSample:
        """The truth now (the same numbers as :meth:`VirtualRobot.ground_truth` gives for
        the fields used here, read straight from MjData)."""
        r = self.robot
        arrays = r.floor_contact_arrays()  # runs the forward pass if the state is stale
        if arrays is None:
            return self._sample_lists(r.contact_forces())
        d = r.data
        sole, toe, fz, flags = {}, {}, {}, {}
        xanchor, qpos, xmat = d.xanchor, d.qpos, d.xmat
        p_toe = np.empty((2, 3))
        axis = np.empty((2, 3))
        for k, side in enumerate(TOE):
            p_toe[k] = xanchor[self._toe_anchor[side]]
            R = xmat[self._foot_body[side]].reshape(3, 3).copy()
            axis[k] = R[:, 0]
            sole[side] = (p_toe[k].copy(), R)
            toe[side] = float(qpos[self._toe_q[side]])
        out = self._feet_out
        mjkernel.feet_truth(arrays[0], arrays[1], arrays[2], p_toe, axis, 1e-3, out)
        for k, side in enumerate(TOE):
            f, count, lo, hi = out[k]
            fz[side] = float(f)
            loaded = f > self.support_force_n
            flags[side] = (loaded, loaded and count > 0 and lo > -0.005,
                           loaded and count > 0 and hi < self._heel_x + 0.03)
        fz_all = out[2, 0]
        zmp = None if fz_all <= 1e-9 else out[3, :3] / fz_all  # VirtualRobot._cop
        return self._finish(d, sole, toe, fz, flags, zmp)

    def _sample_lists(self, contacts: dict) -> TruthSample:
        """:meth:`sample` from :meth:`VirtualRobot.contact_forces` (no compiled kernel)."""
        r = self.robot
        d = r.data
        sole, toe, fz, flags = {}, {}, {}, {}
        xanchor, qpos = d.xanchor, d.qpos
        xmat = d.xmat
        for side in TOE:
            p_toe = xanchor[self._toe_anchor[side]].copy()
            R = xmat[self._foot_body[side]].reshape(3, 3).copy()
            sole[side] = (p_toe, R)
            toe[side] = float(qpos[self._toe_q[side]])
            cs = contacts[side]
            f = sum((c[1][2] for c in cs), 0.0)
            fz[side] = float(f)
            loaded = f > self.support_force_n
            if loaded:
                ax = R[:, 0]
                xs = [float(ax @ (c[0] - p_toe)) for c in cs if c[1][2] > 1e-3]
                on_toe = len(xs) > 0 and min(xs) > -0.005
                on_heel = len(xs) > 0 and max(xs) < self._heel_x + 0.03
            else:
                on_toe = on_heel = False
            flags[side] = (loaded, on_toe, on_heel)
        zmp = r._cop(contacts["right"] + contacts["left"])
        return self._finish(d, sole, toe, fz, flags, zmp)

    def _finish(self, d, sole, toe, fz, flags, zmp) -> TruthSample:
        """The phase (with the rear-foot hysteresis), tilt and the sample."""
        qpos, xmat = d.qpos, d.xmat
        xr, xl = sole["right"][0][0], sole["left"][0][0]
        if self._rear == "left" and xl > xr + 0.02:
            self._rear = "right"
        elif self._rear == "right" and xr > xl + 0.02:
            self._rear = "left"
        lr, ll = flags["right"][0], flags["left"][0]
        if lr and ll:
            rear = self._rear
            front = "left" if rear == "right" else "right"
            suffix = ("_TH" if flags[front][2] else "_T") if flags[rear][1] else ""
            self.phase = SupportPhase[f"DSP_{rear[0].upper()}{suffix}"]
        elif lr or ll:
            side = "right" if lr else "left"
            self.phase = SupportPhase[f"SSP_{side[0].upper()}{'_T' if flags[side][1] else ''}"]
        Rt = xmat[self._torso_body].reshape(3, 3)
        tilt = float(np.arccos(np.clip(Rt[2, 2], -1.0, 1.0)))
        base_z = float(qpos[self._base_z]) if self._base_z is not None \
            else float(d.xpos[self._pelvis][2])
        return TruthSample(float(d.time), None if zmp is None else zmp[:2].copy(),
                           d.subtree_com[self._pelvis].copy(), base_z, tilt, self.phase,
                           sole, toe, fz, qpos[self._qadr])


def margin_in_phase(sample: TruthSample, phase: SupportPhase, desc=None,
                    with_toes: bool = True) -> float | None:
    """Stability margin (m) of the true ZMP in ``phase``'s support polygon at the true foot
    poses (None without a ZMP)."""
    if sample.zmp_m is None:
        return None
    poly = support_polygon(phase, sample.sole_pose["right"], sample.sole_pose["left"],
                           sample.toe_rad["right"], sample.toe_rad["left"], with_toes, desc)
    return float(stability_margin(poly, sample.zmp_m[None, :])[0])


class MarginRecorder:
    """What :func:`margin_in_phase` needs of each tick's sample, in arrays preallocated for
    the whole run (true ZMP, sole poses, toe angles, planned phase): the support polygons
    are built after the run (a convex hull per tick is too slow for the loop), and the
    memory of a walk stays what it is after its first tick however long it runs (keeping
    the samples themselves grew a 200-step walk by about 3.4 KiB per tick)."""

    def __init__(self, ticks: int):
        n = int(ticks)
        self.zmp_m = np.full((n, 2), np.nan)
        self.sole_position_m = np.full((n, 2, 3), np.nan)  # [right, left]
        self.sole_rotation = np.full((n, 2, 3, 3), np.nan)
        self.toe_rad = np.full((n, 2), np.nan)
        self.phase: list[SupportPhase | None] = [None] * n

    def record(self, i: int, sample: TruthSample, phase: SupportPhase) -> None:
        if sample.zmp_m is None:
            return
        self.zmp_m[i] = sample.zmp_m
        for k, side in enumerate(TOE):
            self.sole_position_m[i, k], self.sole_rotation[i, k] = sample.sole_pose[side]
            self.toe_rad[i, k] = sample.toe_rad[side]
        self.phase[i] = phase

    def margins_m(self, out: np.ndarray, with_toes: bool = True, desc=None) -> None:
        """``out[i]``: the margin (m) of every recorded tick i, as :func:`margin_in_phase`
        gives it for the sample (the same arrays, so the same numbers)."""
        for i, phase in enumerate(self.phase):
            if phase is None:
                continue
            pr, pl = self.sole_position_m[i]
            poly = support_polygon(phase, (pr, self.sole_rotation[i, 0]),
                                   (pl, self.sole_rotation[i, 1]), float(self.toe_rad[i, 0]),
                                   float(self.toe_rad[i, 1]), with_toes, desc)
            out[i] = float(stability_margin(poly, self.zmp_m[i][None, :])[0])


def has_fallen(sample: TruthSample, min_base_height_m: float, max_torso_tilt_deg: float
               ) -> str | None:
    if sample.base_height_m < min_base_height_m:
        return f"pelvis at {sample.base_height_m:.3f} m < {min_base_height_m} m"
    if np.degrees(sample.torso_tilt_rad) > max_torso_tilt_deg:
        return (f"torso tilted {np.degrees(sample.torso_tilt_rad):.1f} deg > "
                f"{max_torso_tilt_deg} deg")
    return None


__all__ = ["MarginRecorder", "TruthObserver", "TruthSample", "has_fallen", "margin_in_phase"]
