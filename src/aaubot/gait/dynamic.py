"""The seed's dynamic gait (App. F, Table 6.2): toe-off, foot eq. F.1-F.4, torso F.5-F.14.

Per step (seed step frame, the right foot swinging; timeline eq. 6.8):

* rear (swing) foot rolls on its toe during double support: foot pitch 0 at t1 ->
  theta_b at t2 (slopes 0, F.1/F.4); the toe joint stays on the ground, so the ankle
  follows F.2/F.3 at t2 exactly (the foot is rolled, not splined, in [t1, t2]);
* then swings: ankle x F.2 (t2, t3 = t2 value + l_max... as printed: -l_at - l_step/2 + l_max,
  t4 = -l_at + l_step/2, G2), z F.3 (t3: h_amax, t4: l_an), slopes F.4 plus x slope 0 at
  t4 (it lands at rest, G4); foot pitch back to 0 at t3 and t4;
* waist x F.9-F.10: -l_at - l_step/2 + x_te (t1), -l_at - x_tb (t2), -l_at + x_te (t4,
  the printed "-l_at - x_te" contradicts periodicity, G9), slope V at t2 and t4 (and t1);
* waist y F.12-F.13: -y_mid (t1, t4), -y_mid + y_t (t3), slopes 0; z F.5-F.6: h_tmin (t1,
  t4), h_tmax (t3), slopes 0 at t3, t4; pelvis yaw F.7-F.8 as the static gait's; arms 6.6.

Start: a half step from standing (no toe-off) whose waist accelerates from rest to V; stop:
the mirror, ending at rest with the feet side by side, then a settle to mid-feet.
"""

from __future__ import annotations

import numpy as np

from aaubot.gait.geometry import GaitGeometry, WalkSteps, default_geometry
from aaubot.gait.params import GaitParameters
from aaubot.gait.static import DEG, StepWriter, Values, _phase, _upper_body_knots
from aaubot.gait.task import Segment, TaskPlan


def build_seed_dynamic(params: GaitParameters, steps: int = 2, batch: dict | None = None,
                       geo: GaitGeometry | None = None) -> TaskPlan:
    geo = geo or default_geometry()
    v = Values(params, batch)
    T = params.step_time_s
    T_dsp = (1.0 - params.ssp_fraction) * T
    T_max = params.max_time_fraction * T
    f_start = params.start_time_factor
    L = v.step_length_m + 0.0 * v.foot_separation_m
    V = L / params.cycle_time_s  # average speed (Table 6.2: 1 m/s)
    l_at, l_an = geo.l_at_m, geo.l_an_m
    half_w = v.foot_separation_m / 2 + 0.0 * L
    theta_b = v.toe_angle_deg * DEG + 0.0 * L
    x_tb, x_te = v.torso_xb_fraction * L, v.torso_xe_fraction * L  # F.11 in units of l_step
    w = StepWriter(v.n)
    const = {"pelvis_pitch": v.pelvis_pitch_deg * DEG, "torso_pitch": v.torso_pitch_deg * DEG,
             "torso_yaw": 0.0}
    zero = 0.0 * L
    state = {
        "right_ankle_x": -l_at + zero, "right_ankle_y": -half_w, "right_ankle_z": l_an + zero,
        "left_ankle_x": -l_at + zero, "left_ankle_y": half_w, "left_ankle_z": l_an + zero,
        "right_foot_pitch": zero, "left_foot_pitch": zero,
        "waist_x": -l_at + v.torso_x_m + zero, "waist_y": zero,
        "waist_z": v.torso_height_min_m + zero,
        "pelvis_yaw": zero, "pelvis_roll": zero, "torso_roll": zero,
        "right_arm": v.arm_offset_deg * DEG + zero, "left_arm": v.arm_offset_deg * DEG + zero,
        **const,
    }
    t = 0.0
    w.hold_all(t, state)
    if params.hold_time_s > 0:
        t += params.hold_time_s
        w.hold_all(t, state)
        w.segments.append(Segment(0.0, t, _phase("DSP", "right")))
    walk = WalkSteps(steps, t, T, T_dsp, T_max, f_start, L, half_w, l_at, zero)
    for step in walk:
        kind, frame, (t1, t2, t3, t4) = step.kind, step.frame, step.times_s
        swing, stance = frame.swing, frame.stance
        travel, xs, xe = step.travel_m, step.x_start_m, step.x_end_m
        roll = kind != "start"
        tb = theta_b if roll else zero
        sw = swing
        # --- swing foot: toe-off roll (F.1) in [t1, t2], then the swing splines.
        w.add(f"{sw}_foot_pitch", t1, zero, 0.0)
        w.add(f"{sw}_foot_pitch", t2, tb, 0.0)
        w.add(f"{sw}_foot_pitch", t3, zero)
        w.add(f"{sw}_foot_pitch", t4, zero, 0.0)
        x2 = xs + l_an * np.sin(tb) + l_at * (1 - np.cos(tb))  # F.2 at t2
        z2 = l_at * np.sin(tb) + l_an * np.cos(tb)  # F.3 at t2
        w.add(f"{sw}_ankle_x", t1, frame.x(xs), 0.0)
        w.add(f"{sw}_ankle_x", t2, frame.x(x2), 0.0)
        w.add(f"{sw}_ankle_x", t3, frame.x(xs + v.max_length_fraction * travel))
        w.add(f"{sw}_ankle_x", t4, frame.x(xe), 0.0)
        y_sw = -2 * half_w
        w.add(f"{sw}_ankle_y", t1, frame.y(y_sw), 0.0)
        w.add(f"{sw}_ankle_y", t2, frame.y(y_sw), 0.0)
        w.add(f"{sw}_ankle_y", t3, frame.y(y_sw + v.swing_inset_m), 0.0)
        w.add(f"{sw}_ankle_y", t4, frame.y(y_sw), 0.0)
        w.add(f"{sw}_ankle_z", t1, l_an + zero, 0.0)
        w.add(f"{sw}_ankle_z", t2, z2, 0.0)
        w.add(f"{sw}_ankle_z", t3, v.ankle_height_max_m + zero, 0.0)
        w.add(f"{sw}_ankle_z", t4, l_an + zero, 0.0)
        for c in ("x", "y", "z"):
            key = f"{stance}_ankle_{c}"
            w.add(key, t1, state[key], 0.0)
            w.add(key, t4, state[key], 0.0)
        w.add(f"{stance}_foot_pitch", t1, zero, 0.0)
        w.add(f"{stance}_foot_pitch", t4, zero, 0.0)
        # --- waist x (F.9-F.10)
        if kind == "start":
            w.add("waist_x", t1, frame.x(-l_at + v.torso_x_m), 0.0)
        else:
            w.add("waist_x", t1, frame.x(-l_at - 0.5 * L + x_te), V)
            w.add("waist_x", t2, frame.x(-l_at - x_tb), V)
        if kind == "stop":
            w.add("waist_x", t4, frame.x(-l_at + v.torso_x_m), 0.0)
        else:
            w.add("waist_x", t4, frame.x(-l_at + x_te), V)
        # --- waist y (F.12-F.13), z (F.5-F.6)
        w.add("waist_y", t1, frame.y(-half_w), 0.0)
        w.add("waist_y", t3, frame.y(-half_w + v.torso_y_m), 0.0)
        w.add("waist_y", t4, frame.y(-half_w), 0.0)
        w.add("waist_z", t1, v.torso_height_min_m + zero, 0.0)
        w.add("waist_z", t3, v.torso_height_max_m + zero, 0.0)
        w.add("waist_z", t4, v.torso_height_min_m + zero, 0.0)
        # --- pelvis yaw (F.7-F.8), torso roll and pelvis roll as the static gait's (G5)
        yaw = v.pelvis_yaw_deg * DEG
        _upper_body_knots(v, frame, kind, (t1, t2, t3, t4), w, zero, const)
        w.segments.append(Segment(t1, t2, _phase("DSP", swing, toe=roll),
                                  rolling=swing if roll else None))
        w.segments.append(Segment(t2, t4, _phase("SSP", stance)))
        state[f"{sw}_ankle_x"] = frame.x(xe)
        state["waist_x"] = frame.x(-l_at + (v.torso_x_m if kind == "stop" else x_te))
        state["waist_y"] = frame.y(-half_w)
        state["pelvis_yaw"] = frame.yaw(zero if kind == "stop" else yaw)
        off = v.arm_offset_deg * DEG
        amp = zero if kind == "stop" else v.arm_amplitude_deg * DEG
        state[f"{sw}_arm"], state[f"{stance}_arm"] = off + amp, off - amp
    t = walk.end_s
    last = walk.last_swing
    t_end = t + T_dsp * f_start
    w.hold_all(t_end, state)
    w.segments.append(Segment(t, t_end, _phase("DSP", last)))
    t = t_end
    if params.hold_time_s > 0:
        w.hold_all(t + params.hold_time_s, state)
        w.segments.append(Segment(t, t + params.hold_time_s, _phase("DSP", last)))
    return TaskPlan(w.knots, w.segments, v.n, "seed-dynamic", geo,
                    notes={"steps": steps, "step_time_s": T, "speed_m_s": params.speed_m_s})


__all__ = ["build_seed_dynamic"]
