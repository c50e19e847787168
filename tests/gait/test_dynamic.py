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


@pytest.fixture(scope="module")
def preview_toe_off():
    p = load_preset("dynamic", {"step_length_m": 0.3, "cycle_time_s": 1.0,
                                "toe_angle_deg": 16.0})
    return p, build_task(p, steps=2)


def test_preview_toe_off_rolls_on_the_toe(preview_toe_off):
    """With toe_angle_deg > 0 the preview gait's rear foot rolls on its toe in the double
    support before lift-off (seed App. F, eq. F.1-F.3): phase DSP-X-T, the toe joint fixed
    on the ground, the foot pitched theta_b at lift-off and the toe plate flat (D4)."""
    p, plan = preview_toe_off
    g = default_geometry()
    rolls = [s for s in plan.segments if s.rolling is not None]
    # start step without a roll; 2 full steps and the stop step roll
    assert len(rolls) == 3 and all(s.phase.seed_name.endswith("-T") for s in rolls)
    tb = p.toe_angle_deg * DEG
    for seg in rolls:
        t = np.linspace(seg.start_s, seg.end_s - 1e-9, 20)
        s = plan.sample(t)
        side = seg.rolling
        sole = s.sole_position_m[side][:, 0]
        assert np.ptp(sole, axis=0).max() < 1e-12 and abs(sole[0, 2]) < 1e-12
        assert s.toe_rad[side][-1, 0] == pytest.approx(-tb, abs=1e-6)
        ankle = s.ankle_m[side][-1, 0]
        assert ankle[2] == pytest.approx(g.l_at_m * np.sin(tb) + g.l_an_m * np.cos(tb),
                                         abs=1e-6)


def test_passive_toe_rests_on_the_floor_after_toe_off(preview_toe_off):
    """After lift-off the foot is pitched toe down by theta_b with its toe joint on the
    floor: the spring toe keeps its tip on the floor (deflected) until the plate clears,
    then rests at 0 for the rest of the swing; the tip never goes below the floor."""
    p, plan = preview_toe_off
    g = default_geometry()
    k = next(i for i, s in enumerate(plan.segments) if s.rolling is not None)
    side, seg = plan.segments[k].rolling, plan.segments[k + 1]
    assert seg.phase.is_double_support is False
    t = np.linspace(seg.start_s, seg.end_s - 1e-9, 400)
    s = plan.sample(t)
    toe = s.toe_rad[side][:, 0]
    z = s.sole_position_m[side][:, 0, 2]
    pitch = np.arctan2(-s.foot_rotation[side][:, 0, 2, 0], s.foot_rotation[side][:, 0, 0, 0])
    tip = z - g.toe_length_m * np.sin(pitch + toe)
    assert tip.min() > -1e-9  # never below the floor
    deflected = toe < -1e-9
    assert deflected[0] and toe[0] == pytest.approx(-p.toe_angle_deg * DEG, abs=1e-6)
    assert np.abs(tip[deflected]).max() < 1e-9  # deflected only while the tip touches
    first_rest = int(np.argmin(deflected))
    assert first_rest > 0 and not deflected[first_rest:].any()  # then at rest for good


def test_preview_default_evaluator_follows_the_limits_reading():
    """The preview planner's default evaluator (IK, FK, limits) is cached; the cache must be
    keyed on the active Table 5.3 reading (D10), or a process that switches `robot.limits`
    plans with the first reading's description.  Before the key, the second call below got
    the kinematic evaluator inside the literal block."""
    from aaubot.gait.preview import _default_evaluator
    from aaubot.robot.description import robot_description, use_limits
    from aaubot.robot.joints import Joint

    with use_limits("kinematic"):
        kin = _default_evaluator()
    with use_limits("literal"):
        lit = _default_evaluator()
    assert kin.desc is robot_description("kinematic")
    assert lit.desc is robot_description("literal")
    j = Joint.LEFT_HIP_PITCH.index  # joint 9: -81..+11 deg kinematic, -11..+81 literal
    assert np.degrees(lit.upper[j]) == pytest.approx(81.0)
    assert np.degrees(kin.upper[j]) == pytest.approx(11.0)
    with use_limits("kinematic"):
        assert _default_evaluator() is kin  # still cached per reading
