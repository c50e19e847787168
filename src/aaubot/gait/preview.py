"""ZMP preview control on the cart-table / linear inverted pendulum (Kajita et al. 2003).

Model (per horizontal axis), state x = (c, c_dot, c_ddot), input the CoM jerk u, sample
time dt:

    x[k+1] = A x[k] + B u[k],    p[k] = C x[k],    C = (1, 0, -z_c / g)

(p is the ZMP of a point mass at constant height z_c).  The preview controller of
Katayama et al. (1985) as used by Kajita et al. (2003) minimises
sum Q_e e^2 + R u^2 (e = p - p_ref) with the integral of the error in the state:

    u[k] = -G_i sum_{i<=k} e[i] - G_x x[k] - sum_{j=1}^{N_L} G_p[j] p_ref[k+j]

with G_i, G_x from the discrete Riccati equation of the augmented system and the preview
gains G_p[j] from its closed loop; N_L = preview_time / dt (1.6 s in Kajita 2003).

Gait: footsteps from the step length and the foot separation, ZMP reference at the support
foot centre (``zmp_x_offset_m`` ahead of it) at lift-off, rolling ``zmp_roll_m`` forward
through single support and moving linearly to the next foot in double support; with
``toe_angle_deg`` > 0 the rear foot rolls on its toe in that double support (toe-off, seed
App. F); swing feet as the static gait's splines (t3 x knot without a
slope); the waist is moved so that the *whole-body* CoM follows the pendulum's CoM (three
fixed-point corrections through the IK and FK); then Kajita's second stage: the ZMP of the
multi-body motion (eq. 2.7-2.8) is compared with the reference and its error fed through
the preview controller once more as a CoM correction.  z_c is the CoM height of the
standing pose at the waist height ``torso_height_max_m``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg import solve_discrete_are

from aaubot.gait.geometry import GaitGeometry, WalkSteps, default_geometry
from aaubot.gait.params import GaitParameters
from aaubot.gait.splines import Knot
from aaubot.gait.static import DEG, StepWriter, Values, _phase, _upper_body_knots
from aaubot.gait.task import Segment, TaskPlan
from aaubot.robot.description import GRAVITY_M_S2

CORRECTION_ITERATIONS = 3
PREVIEW_DT_S = 0.01


@dataclass(frozen=True)
class PreviewGains:
    """Gains of the preview controller for one (z_c, dt, horizon, R/Q)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Gi: float
    Gx: np.ndarray  # (3,)
    Gp: np.ndarray  # (N_L,)
    dt_s: float


@lru_cache(maxsize=32)
def preview_gains(com_height_m: float, dt_s: float, preview_time_s: float,
                  r_over_q: float) -> PreviewGains:
    """Katayama/Kajita preview gains (discrete Riccati equation of the augmented system)."""
    dt = dt_s
    A = np.array([[1.0, dt, dt**2 / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    B = np.array([[dt**3 / 6], [dt**2 / 2], [dt]])
    C = np.array([[1.0, 0.0, -com_height_m / GRAVITY_M_S2]])
    # augmented state (sum of e, x): e[k+1] = e[k] + C A dx + C B du (incremental form)
    At = np.block([[np.eye(1), C @ A], [np.zeros((3, 1)), A]])
    Bt = np.vstack([C @ B, B])
    Q = np.diag([1.0, 0.0, 0.0, 0.0])
    R = np.array([[r_over_q]])
    P = solve_discrete_are(At, Bt, Q, R)
    S = R + Bt.T @ P @ Bt
    K = np.linalg.solve(S, Bt.T @ P @ At)
    Gi, Gx = float(K[0, 0]), K[0, 1:].copy()
    Ac = At - Bt @ K
    n = max(1, int(round(preview_time_s / dt)))
    Gp = np.zeros(n)
    X = -Ac.T @ P @ np.array([[1.0], [0.0], [0.0], [0.0]])
    Gp[0] = -Gi
    for j in range(1, n):
        Gp[j] = float(np.linalg.solve(S, Bt.T @ X)[0, 0])
        X = Ac.T @ X
    return PreviewGains(A, B, C, Gi, Gx, Gp, dt)


def preview_track(p_ref: np.ndarray, gains: PreviewGains, x0: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """CoM (N, C) and model ZMP (N, C) for ZMP references p_ref (N, C) sampled at dt.

    The reference is held at its last value for the preview beyond the end.  Incremental
    form of Katayama's controller: du = -G_i e - G_x dx - sum G_p dp_ref."""
    p_ref = np.atleast_2d(np.asarray(p_ref, dtype=float).T).T
    N, Cn = p_ref.shape
    nl = len(gains.Gp)
    pad = np.vstack([p_ref, np.repeat(p_ref[-1:], nl + 1, axis=0)])
    x = np.zeros((3, Cn)) if x0 is None else np.array(x0, dtype=float).reshape(3, -1).copy()
    if x0 is None:
        x[0] = p_ref[0]
    esum = np.zeros(Cn)
    u = np.zeros(Cn)
    com = np.empty((N, Cn))
    zmp = np.empty((N, Cn))
    for k in range(N):
        p = gains.C[0] @ x
        com[k], zmp[k] = x[0], p
        esum += p - p_ref[k]
        u = -gains.Gi * esum - gains.Gx @ x - gains.Gp @ pad[k + 1:k + 1 + nl]
        x = gains.A @ x + gains.B * u
    return com, zmp


def build_preview(params: GaitParameters, steps: int = 2, batch: dict | None = None,
                  geo: GaitGeometry | None = None, evaluator=None) -> TaskPlan:
    """Preview-control gait (see the module docstring) for C candidates."""
    geo = geo or default_geometry()
    v = Values(params, batch)
    ev = evaluator or _default_evaluator()
    T = params.step_time_s
    T_dsp = (1.0 - params.ssp_fraction) * T
    T_max = params.max_time_fraction * T
    f_start = params.start_time_factor
    L = v.step_length_m + 0.0 * v.foot_separation_m
    half_w = v.foot_separation_m / 2 + 0.0 * L
    zero = 0.0 * L
    l_at, l_an = geo.l_at_m, geo.l_an_m
    toe_b = v.toe_angle_deg * DEG + zero
    n = v.n
    w = StepWriter(n)
    const = {"pelvis_pitch": v.pelvis_pitch_deg * DEG, "torso_pitch": v.torso_pitch_deg * DEG,
             "torso_yaw": 0.0, "waist_z": v.torso_height_max_m + zero}
    foot = {"right": np.stack([-l_at + zero, -half_w, l_an + zero]),
            "left": np.stack([-l_at + zero, half_w, l_an + zero])}
    arm0 = v.arm_offset_deg * DEG + zero
    t = 0.0
    # ZMP reference knots: (time, x (C,), y (C,)) piecewise linear
    centre_dx = 0.5 * (geo.toe_length_m - geo.sole_heel_m) + v.zmp_x_offset_m  # toe origin
    zmp_knots = [(0.0, centre_dx + zero, zero)]

    def hold(t_hold):
        for side in ("right", "left"):
            for k, c in enumerate("xyz"):
                w.add(f"{side}_ankle_{c}", t_hold, foot[side][k], 0.0)
            w.add(f"{side}_foot_pitch", t_hold, zero, 0.0)
        for c, val in const.items():
            w.add(c, t_hold, val, 0.0)
        for c in ("pelvis_yaw", "pelvis_roll", "torso_roll"):
            w.add(c, t_hold, zero, 0.0)

    hold(t)
    w.add("right_arm", t, arm0, 0.0)
    w.add("left_arm", t, arm0, 0.0)
    if params.hold_time_s > 0:
        t += params.hold_time_s
        hold(t)
        w.segments.append(Segment(0.0, t, _phase("DSP", "right")))
        zmp_knots.append((t, centre_dx + zero, zero))
    walk = WalkSteps(steps, t, T, T_dsp, T_max, f_start, L, half_w, l_at, zero)
    for step in walk:
        kind, frame, (t1, t2, t3, t4) = step.kind, step.frame, step.times_s
        swing, stance = frame.swing, frame.stance
        ox, oy = frame.origin_x_m, frame.origin_y_m
        travel, xs, xe = step.travel_m, step.x_start_m, step.x_end_m
        sw = swing
        # toe-off (seed App. F, eq. F.1-F.3): in the double support before lift-off the
        # rear foot rolls on its toe plate, foot pitch 0 at t1 -> theta_b at t2; the ankle
        # follows the roll about the toe joint (the task plan's rolling segment)
        roll = kind != "start" and bool(np.any(toe_b > 0.0))
        tb = toe_b if roll else zero
        x2 = xs + l_an * np.sin(tb) + l_at * (1 - np.cos(tb))  # F.2 at t2
        z2 = l_at * np.sin(tb) + l_an * np.cos(tb)  # F.3 at t2
        w.add(f"{sw}_ankle_x", t2, frame.x(x2), 0.0)
        w.add(f"{sw}_ankle_x", t3, frame.x(xs + v.max_length_fraction * travel))
        w.add(f"{sw}_ankle_x", t4, frame.x(xe), 0.0)
        w.add(f"{sw}_ankle_y", t2, frame.y(-2 * half_w), 0.0)
        w.add(f"{sw}_ankle_y", t3, frame.y(-2 * half_w + v.swing_inset_m), 0.0)
        w.add(f"{sw}_ankle_y", t4, frame.y(-2 * half_w), 0.0)
        w.add(f"{sw}_ankle_z", t2, z2 + zero, 0.0)
        w.add(f"{sw}_ankle_z", t3, v.ankle_height_max_m + zero, 0.0)
        w.add(f"{sw}_ankle_z", t4, l_an + zero, 0.0)
        for c in range(3):
            key = f"{stance}_ankle_{'xyz'[c]}"
            w.add(key, t1, foot[stance][c], 0.0)
            w.add(key, t4, foot[stance][c], 0.0)
        for side in ("right", "left"):
            w.add(f"{side}_foot_pitch", t1, zero, 0.0)
            w.add(f"{side}_foot_pitch", t4, zero, 0.0)
        w.add(f"{sw}_foot_pitch", t2, tb + zero, 0.0)
        w.add(f"{sw}_foot_pitch", t3, v.swing_pitch_deg * DEG + zero, 0.0)
        _upper_body_knots(v, frame, kind, (t1, t2, t3, t4), w, zero, const)
        w.segments.append(Segment(t1, t2, _phase("DSP", swing, toe=roll),
                                  rolling=swing if roll else None))
        w.segments.append(Segment(t2, t4, _phase("SSP", stance)))
        # ZMP reference: to the stance foot centre during DSP, then rolling forward by
        # zmp_roll_m through SSP (heel to toe: with toe-off the foot is on its toe plate
        # in the next double support)
        stance_centre = (ox + centre_dx, oy + zero)
        zmp_knots.append((t2, *stance_centre))
        zmp_knots.append((t4, stance_centre[0] + v.zmp_roll_m, stance_centre[1]))
        foot[swing] = np.stack([frame.x(xe), frame.y(-2 * half_w), l_an + zero])
    t, last, toe_x = walk.end_s, walk.last_swing, walk.toe_x_m
    t_end = t + T_dsp * f_start
    hold(t_end)
    mid_x = 0.5 * (toe_x["right"] + toe_x["left"]) + centre_dx
    zmp_knots.append((t_end, mid_x, zero))
    w.segments.append(Segment(t, t_end, _phase("DSP", last)))
    for a in ("right_arm", "left_arm"):
        w.add(a, t_end, arm0, 0.0)
    t = t_end
    if params.hold_time_s > 0:
        t += params.hold_time_s
        hold(t)
        w.segments.append(Segment(t_end, t, _phase("DSP", last)))
        zmp_knots.append((t, mid_x, zero))
    for a in ("right_arm", "left_arm"):
        w.add(a, t, arm0, 0.0)
    # --- preview control on the ZMP reference (x and y, all candidates at once)
    dt = PREVIEW_DT_S
    tk = np.arange(int(np.floor(t / dt + 1e-9)) + 1) * dt
    if tk[-1] < t - 1e-12:
        tk = np.append(tk, t)
    kt = np.array([z[0] for z in zmp_knots])
    zx = np.stack([np.broadcast_to(z[1], (n,)) for z in zmp_knots])
    zy = np.stack([np.broadcast_to(z[2], (n,)) for z in zmp_knots])
    ref = np.stack([np.stack([np.interp(tk, kt, zx[:, c]) for c in range(n)], 1),
                    np.stack([np.interp(tk, kt, zy[:, c]) for c in range(n)], 1)])  # (2,N,C)
    # waist (first guess): the standing offset waist - CoM
    knots = dict(w.knots)
    waist_const = {"waist_x": [Knot(0.0, zero, 0.0), Knot(t, zero, 0.0)],
                   "waist_y": [Knot(0.0, zero, 0.0), Knot(t, zero, 0.0)]}
    probe = TaskPlan({**knots, **waist_const}, w.segments, n, "preview", geo)
    s0 = probe.sample(np.array([0.0]))
    _, _, _, _, com0 = ev.solve(s0, links=False)
    z_c = float(np.mean(com0[0, :, 2]))
    gains = preview_gains(z_c, dt, params.preview_time_s, params.zmp_weight_ratio)
    com_ref = np.stack([preview_track(ref[a], gains)[0] for a in range(2)])  # (2, N, C)
    offset = np.zeros_like(com_ref)  # waist - CoM
    offset[0] += 0.0 - com0[0, :, 0]
    offset[1] += 0.0 - com0[0, :, 1]

    def make(waist_xy):
        wk = {"waist_x": [Knot(float(tt), waist_xy[0, i]) for i, tt in enumerate(tk)],
              "waist_y": [Knot(float(tt), waist_xy[1, i]) for i, tt in enumerate(tk)]}
        return TaskPlan({**knots, **wk}, w.segments, n, "preview", geo,
                        notes={"steps": steps, "step_time_s": T,
                               "speed_m_s": params.speed_m_s, "com_height_m": z_c})

    waist = com_ref + offset
    for _ in range(CORRECTION_ITERATIONS):
        plan = make(waist)
        s = plan.sample(tk)
        _, _, _, _, com = ev.solve(s, links=False)
        err = np.moveaxis(com[..., :2], -1, 0) - com_ref  # (2, N, C)
        waist = waist - err
    # Kajita 2003, second stage: multibody ZMP error through the preview controller again
    plan = make(waist)
    s = plan.sample(tk)
    _, _, link_com, link_rot, com = ev.solve(s)
    zmp_mb = np.moveaxis(ev.zmp(tk, link_com, link_rot), -1, 0)  # (2, N, C)
    dc = np.stack([preview_track(ref[a] - zmp_mb[a], gains, np.zeros(3))[0]
                   for a in range(2)])
    waist = waist + dc
    plan = make(waist)
    plan.notes["zmp_reference"] = (tk, ref)
    return plan


def _default_evaluator():
    """The evaluator of the active Table 5.3 reading (``robot.limits``, D10): cached per
    reading, so that a process that switches readings gets the one it asks for."""
    from aaubot.robot.description import active_limits

    return _evaluator_for(active_limits())


@lru_cache(maxsize=2)
def _evaluator_for(reading):
    from aaubot.gait.evaluate import Evaluator
    from aaubot.robot.description import robot_description

    return Evaluator(robot_description(reading))


__all__ = ["PreviewGains", "build_preview", "preview_gains", "preview_track"]
