"""Static gait (seed 6.3.3-6.3.6): timeline eq. 6.8, foot eq. 6.9-6.11, torso eq. 6.12-6.21,
arms eq. 6.6-6.7, start and stop steps.

Every step is written in the seed's step frame (origin at the stance toe, the right foot
swinging; :class:`~aaubot.gait.geometry.StepFrame` mirrors left steps) with the knots

=========  ==============================  ==============================  ============
 knot       swing ankle x (eq. 6.9)         waist x (6.16) / y (6.19)       waist z (6.12)
=========  ==============================  ==============================  ============
 t1         -l_at - l_step/2                -l_at - l_step/2 + x_t /        h_tmin
                                            -y_mid - y_t  (slope 0)
 t2         -l_at - l_step/2 (slope 0)      -l_at + x_t / -y_mid + y_t       h_tmax (0)
                                            (slope 0)
 t3         t2 value + l_max (slope 0)      same                            h_tmax
 t4         -l_at + l_step/2 (slope 0) G2   same                            h_tmin (0)
=========  ==============================  ==============================  ============

swing ankle z (6.10-6.11): l_an at t1, t2, t4 and h_amax at t3, slopes 0 at t2, t3, t4;
pelvis yaw (6.14-6.15): -theta_p at t1, t2 (slope 0), +theta_p at t4 (slope 0); arms
(6.6-6.7): the swing-side arm from offset - A (t1) to offset + A (t4), the other arm the
reverse, slopes 0.  t1..t4 of eq. 6.8 with T_step = T_cycle / 2 (G1).

Corrections and additions (docs/seed-deviations.md): G1 step time, G2 the sign of
x_a(t4) (the foot ends half a step *ahead*), G3 "torso" = waist joint, G4 slopes at t2 of
the foot (it leaves the ground from rest) and periodic slopes at t1 (= t4 of the previous
step), G5 the added pelvis pitch, torso pitch/roll, pelvis roll, swing inset and arm offset.

Start (6.3.6): feet side by side, waist centred at h_tmin, then a half step of the right
foot (travel l_step/2) while the waist moves over the left foot; stop: a half step that
brings the rear foot beside the front one and a double-support settle back to the centre.
"""

from __future__ import annotations

import numpy as np

from aaubot.dynamics.phases import SupportPhase
from aaubot.gait.geometry import GaitGeometry, StepFrame, WalkSteps, default_geometry
from aaubot.gait.params import GaitParameters
from aaubot.gait.splines import Knot
from aaubot.gait.task import CHANNELS, Segment, TaskPlan

DEG = np.pi / 180.0


def _phase(kind: str, side: str, toe: bool = False) -> SupportPhase:
    letter = "R" if side == "right" else "L"
    return SupportPhase.parse(f"{kind}-{letter}" + ("-T" if toe else ""))


class Values:
    """Parameter access for C candidates: each name is a float or a (C,) array.

    ``batch`` maps names to arrays of length C overriding the scalar parameters."""

    def __init__(self, params: GaitParameters, batch: dict | None = None):
        self.params = params
        self.batch = {k: np.asarray(v, dtype=float) for k, v in (batch or {}).items()}
        lens = {len(v) for v in self.batch.values()}
        if len(lens) > 1:
            raise ValueError("all batched parameters need the same length")
        self.n = lens.pop() if lens else 1
        from aaubot.gait.params import SCHEMA

        for k in self.batch:
            if SCHEMA[k].timing:
                raise ValueError(f"{k} changes the timeline; candidates are batched per "
                                 "timeline (give it as a scalar)")

    def __getattr__(self, name: str):
        if name in ("params", "batch", "n"):
            raise AttributeError(name)
        if name in self.batch:
            return self.batch[name]
        return getattr(self.params, name)


class StepWriter:
    """Collects the knots of every channel over a plan, step by step."""

    def __init__(self, n: int):
        self.knots: dict[str, list[Knot]] = {c: [] for c in CHANNELS}
        self.segments: list[Segment] = []
        self.n = n

    def add(self, channel: str, t: float, value, slope=None) -> None:
        self.knots[channel].append(Knot(float(t), value, slope))

    def hold_all(self, t: float, state: dict) -> None:
        """Knots with slope 0 for every channel at the current state (rest)."""
        for c in CHANNELS:
            self.add(c, t, state[c], 0.0)


def _arms(v: Values, frame: StepFrame, t1: float, t4: float, w: StepWriter,
          start: bool, stop: bool) -> None:
    off, amp = v.arm_offset_deg * DEG, v.arm_amplitude_deg * DEG
    a0 = 0.0 if start else amp
    a1 = 0.0 if stop else amp
    w.add(f"{frame.swing}_arm", t1, off - a0, 0.0)
    w.add(f"{frame.swing}_arm", t4, off + a1, 0.0)
    w.add(f"{frame.stance}_arm", t1, off + a0, 0.0)
    w.add(f"{frame.stance}_arm", t4, off - a1, 0.0)


def _upper_body_knots(v: Values, frame: StepFrame, kind: str, times: tuple, w: StepWriter,
                      zero, const: dict) -> None:
    """Pelvis yaw (F.7-F.8), torso roll and pelvis roll toward the stance foot at t3, the
    constant channels and the arms, for one step of the dynamic gaits (seed App. F and the
    preview-control gait share them; the static gait's torso roll differs, G5)."""
    t1, t2, t3, t4 = times
    yaw = v.pelvis_yaw_deg * DEG
    w.add("pelvis_yaw", t1, frame.yaw(zero if kind == "start" else -yaw), 0.0)
    w.add("pelvis_yaw", t4, frame.yaw(zero if kind == "stop" else yaw), 0.0)
    r = v.torso_roll_deg * DEG
    w.add("torso_roll", t1, zero, 0.0)
    w.add("torso_roll", t3, frame.roll(-r), 0.0)
    w.add("torso_roll", t4, zero, 0.0)
    hike = v.pelvis_roll_deg * DEG
    w.add("pelvis_roll", t1, zero, 0.0)
    w.add("pelvis_roll", t2, zero, 0.0)
    w.add("pelvis_roll", t3, frame.roll(-hike), 0.0)
    w.add("pelvis_roll", t4, zero, 0.0)
    for c, val in const.items():
        w.add(c, t1, val, 0.0)
        w.add(c, t4, val, 0.0)
    _arms(v, frame, t1, t4, w, kind == "start", kind == "stop")


def build_static(params: GaitParameters, steps: int = 2, batch: dict | None = None,
                 geo: GaitGeometry | None = None) -> TaskPlan:
    """The static-gait task plan: hold, start half step, ``steps`` full steps (left foot
    first), stop half step, settle, hold.  ``batch`` gives (C,) arrays of non-timing
    parameters for a vectorised sweep."""
    geo = geo or default_geometry()
    v = Values(params, batch)
    if steps < 0:
        raise ValueError("steps must be >= 0")
    T = params.step_time_s
    T_dsp = (1.0 - params.ssp_fraction) * T
    T_max = params.max_time_fraction * T
    f_start = params.start_time_factor
    L = v.step_length_m
    l_at, l_an = geo.l_at_m, geo.l_an_m
    half_w = v.foot_separation_m / 2
    w = StepWriter(v.n)
    const = {"pelvis_pitch": v.pelvis_pitch_deg * DEG, "torso_pitch": v.torso_pitch_deg * DEG,
             "torso_yaw": 0.0}
    # Start pose (world): toes at x = 0, y = +-w/2; waist centred over the ankles + x_t.
    state = {
        "right_ankle_x": -l_at + 0 * L, "right_ankle_y": -half_w + 0 * L, "right_ankle_z": l_an,
        "left_ankle_x": -l_at + 0 * L, "left_ankle_y": half_w + 0 * L, "left_ankle_z": l_an,
        "right_foot_pitch": 0.0, "left_foot_pitch": 0.0,
        "waist_x": -l_at + v.torso_x_m, "waist_y": 0.0 * L, "waist_z": v.torso_height_min_m,
        "pelvis_yaw": 0.0, "pelvis_roll": 0.0, "torso_roll": 0.0,
        "right_arm": v.arm_offset_deg * DEG, "left_arm": v.arm_offset_deg * DEG, **const,
    }
    t = 0.0
    w.hold_all(t, state)
    t += params.hold_time_s
    if params.hold_time_s > 0:
        w.hold_all(t, state)
        w.segments.append(Segment(0.0, t, _phase("DSP", "right")))
    walk = WalkSteps(steps, t, T, T_dsp, T_max, f_start, L, half_w, l_at, 0.0 * L)
    for step in walk:
        kind, frame, (t1, t2, t3, t4) = step.kind, step.frame, step.times_s
        swing, stance = frame.swing, frame.stance
        travel, xs, xe = step.travel_m, step.x_start_m, step.x_end_m
        # --- swing foot (eq. 6.9-6.11), seed frame -> world through `frame`.
        sw = swing
        w.add(f"{sw}_ankle_x", t2, frame.x(xs), 0.0)
        w.add(f"{sw}_ankle_x", t3, frame.x(xs + v.max_length_fraction * travel), 0.0)
        w.add(f"{sw}_ankle_x", t4, frame.x(xe), 0.0)
        y_sw = -2 * half_w
        w.add(f"{sw}_ankle_y", t2, frame.y(y_sw), 0.0)
        w.add(f"{sw}_ankle_y", t3, frame.y(y_sw + v.swing_inset_m), 0.0)
        w.add(f"{sw}_ankle_y", t4, frame.y(y_sw), 0.0)
        w.add(f"{sw}_ankle_z", t2, l_an + 0 * L, 0.0)
        w.add(f"{sw}_ankle_z", t3, v.ankle_height_max_m + 0 * L, 0.0)
        w.add(f"{sw}_ankle_z", t4, l_an + 0 * L, 0.0)
        # --- stance foot: fixed.
        for c in ("x", "y", "z"):
            key = f"{stance}_ankle_{c}"
            w.add(key, t1, state[key], 0.0)
            w.add(key, t4, state[key], 0.0)
        for side in ("right", "left"):
            w.add(f"{side}_foot_pitch", t1, 0.0, 0.0)
            w.add(f"{side}_foot_pitch", t4, 0.0, 0.0)
        w.add(f"{sw}_foot_pitch", t2, 0.0, 0.0)
        w.add(f"{sw}_foot_pitch", t3, v.swing_pitch_deg * DEG, 0.0)
        # --- waist (eq. 6.16-6.21) and height (6.12-6.13).
        x_t1 = -l_at + v.torso_x_m + (0.0 if kind == "start" else -0.5 * L)
        x_t2 = -l_at + v.torso_x_m
        y_t1 = -half_w - (0.0 if kind == "start" else v.torso_y_m)
        y_t2 = -half_w + v.torso_y_m
        w.add("waist_x", t1, frame.x(x_t1), 0.0)
        w.add("waist_x", t2, frame.x(x_t2), 0.0)
        w.add("waist_x", t4, frame.x(x_t2), 0.0)
        w.add("waist_y", t1, frame.y(y_t1), 0.0)
        w.add("waist_y", t2, frame.y(y_t2), 0.0)
        w.add("waist_y", t4, frame.y(y_t2), 0.0)
        w.add("waist_z", t1, v.torso_height_min_m + 0 * L)
        w.add("waist_z", t2, v.torso_height_max_m + 0 * L, 0.0)
        w.add("waist_z", t3, v.torso_height_max_m + 0 * L)
        w.add("waist_z", t4, v.torso_height_min_m + 0 * L, 0.0)
        # --- pelvis yaw (eq. 6.14-6.15), torso roll and pelvis roll (G5).
        yaw = v.pelvis_yaw_deg * DEG
        w.add("pelvis_yaw", t1, frame.yaw(0.0 if kind == "start" else -yaw), 0.0)
        w.add("pelvis_yaw", t2, frame.yaw(-yaw), 0.0)
        w.add("pelvis_yaw", t4, frame.yaw(0.0 if kind == "stop" else yaw), 0.0)
        roll = v.torso_roll_deg * DEG  # +roll about x leans toward -y (the seed's right foot)
        w.add("torso_roll", t1, frame.roll(0.0 if kind == "start" else roll), 0.0)
        w.add("torso_roll", t2, frame.roll(-roll), 0.0)
        w.add("torso_roll", t4, frame.roll(-roll), 0.0)
        hike = v.pelvis_roll_deg * DEG  # -roll about x raises the -y (swing) hip
        w.add("pelvis_roll", t1, 0.0, 0.0)
        w.add("pelvis_roll", t2, 0.0, 0.0)
        w.add("pelvis_roll", t3, frame.roll(-hike), 0.0)
        w.add("pelvis_roll", t4, 0.0, 0.0)
        for c, val in const.items():
            w.add(c, t1, val, 0.0)
            w.add(c, t4, val, 0.0)
        _arms(v, frame, t1, t4, w, kind == "start", kind == "stop")
        w.segments.append(Segment(t1, t2, _phase("DSP", swing)))
        w.segments.append(Segment(t2, t4, _phase("SSP", stance)))
        # Update the state at t4 (world values).
        state[f"{sw}_ankle_x"] = frame.x(xe)
        state["waist_x"], state["waist_y"] = frame.x(x_t2), frame.y(y_t2)
        state["waist_z"] = v.torso_height_min_m + 0 * L
        state["pelvis_yaw"] = frame.yaw(0.0 if kind == "stop" else yaw)
        state["torso_roll"] = frame.roll(-roll)
        off, amp = v.arm_offset_deg * DEG, (0.0 if kind == "stop" else v.arm_amplitude_deg * DEG)
        state[f"{sw}_arm"], state[f"{stance}_arm"] = off + amp, off - amp
    t = walk.end_s
    # Settle (the stop's inverse of the start): waist back to the centre, torso upright.
    last_swing = walk.last_swing
    t_end = t + T_dsp * f_start
    state["waist_y"] = 0.0 * L
    state["torso_roll"] = 0.0
    w.hold_all(t_end, state)
    w.segments.append(Segment(t, t_end, _phase("DSP", last_swing)))
    t = t_end
    if params.hold_time_s > 0:
        w.hold_all(t + params.hold_time_s, state)
        w.segments.append(Segment(t, t + params.hold_time_s, _phase("DSP", last_swing)))
    plan = TaskPlan(w.knots, w.segments, v.n, "static", geo,
                    notes={"steps": steps, "step_time_s": T, "speed_m_s": params.speed_m_s})
    return plan


__all__ = ["Values", "build_static"]
