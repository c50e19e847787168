"""Dynamic gaits: the seed's toe-off roll (eq. F.1-F.3) and the preview controller."""

import numpy as np
import pytest

from aaubot.gait.geometry import default_geometry
from aaubot.gait.params import load_preset
from aaubot.gait.plan import build_task
from aaubot.gait.preview import preview_gains, preview_track

DEG = np.pi / 180


def test_toe_off_roll_matches_eq_f2_f3():
    p = load_preset("seed-dynamic", {"step_length_m": 0.3, "cycle_time_s": 1.2})
    plan = build_task(p, steps=1)
    g = default_geometry()
    seg = next(s for s in plan.segments if s.phase.seed_name.endswith("-T"))
    assert seg.rolling is not None
    t = np.linspace(seg.start_s, seg.end_s - 1e-9, 30)  # end: the next segment starts
    s = plan.sample(t)
    side = seg.rolling
    sole = s.sole_position_m[side][:, 0]
    assert np.ptp(sole, axis=0).max() < 1e-12  # the toe joint stays where it was
    tb = p.toe_angle_deg * DEG
    toe_x = sole[0, 0]
    ankle_end = s.ankle_m[side][-1, 0]
    # eq. F.2 / F.3 at t2, with the toe joint (not x = 0) as the rear foot's origin
    assert ankle_end[0] == pytest.approx(toe_x - g.l_at_m + g.l_an_m * np.sin(tb)
                                         + g.l_at_m * (1 - np.cos(tb)), abs=1e-9)
    assert ankle_end[2] == pytest.approx(g.l_at_m * np.sin(tb) + g.l_an_m * np.cos(tb),
                                         abs=1e-9)
    # the toe joint angle is minus the foot pitch: the toe plate stays flat (D4)
    assert s.toe_rad[side][-1, 0] == pytest.approx(-tb, abs=1e-9)


def test_preview_control_tracks_a_zmp_step_with_anticipation():
    z_c, dt = 0.8, 0.01
    gains = preview_gains(z_c, dt, 1.6, 1e-6)
    n = 600
    ref = np.zeros((n, 1))
    ref[300:] = 0.1  # the ZMP steps 0.1 m at t = 3 s
    com, zmp = preview_track(ref, gains)
    assert abs(com[150, 0]) < 1e-4  # at rest long before the step (1.5 s of preview)
    assert com[299, 0] > 0.005  # ... but moving before it (anticipation, Kajita 2003)
    assert com[-1, 0] == pytest.approx(0.1, abs=1e-3)  # settles over the new ZMP
    # the model ZMP follows the reference closely except around the step itself
    away = np.r_[0:280, 330:n]
    assert np.abs(zmp[away, 0] - ref[away, 0]).max() < 0.01


def test_preview_gait_keeps_the_zmp_inside_the_polygon():
    p = load_preset("dynamic", {"step_length_m": 0.1, "cycle_time_s": 1.6})
    plan = build_task(p, steps=2)
    from aaubot.gait.evaluate import Evaluator

    e = Evaluator().evaluate(plan, plan.sample_times(per_step=30, step_time_s=p.step_time_s),
                             "zmp")
    assert e.stability_margin_m[0] > 0.02  # by construction: ZMP near the foot centres
