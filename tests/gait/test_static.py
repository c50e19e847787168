"""The static gait follows the seed's knots (eq. 6.8-6.21) and the IK reproduces it."""

import numpy as np
import pytest

from aaubot.gait.geometry import default_geometry
from aaubot.gait.params import load_preset
from aaubot.gait.plan import build_task
from aaubot.gait.static import build_static
from aaubot.kinematics.batch import BatchKinematics
from aaubot.kinematics.ik import InverseKinematics

DEG = np.pi / 180
TOL = 1e-9  # knot values are reproduced to spline rounding (float64)


@pytest.fixture(scope="module")
def seed_plan():
    return load_preset("seed-static"), build_static(load_preset("seed-static"), steps=2)


def test_timeline_eq_6_8(seed_plan):
    p, plan = seed_plan
    assert p.step_time_s == 25.0  # T_cycle 50 s holds two steps (G1)
    names = [s.phase.seed_name for s in plan.segments]
    assert names == ["DSP-R", "DSP-R", "SSP-L", "DSP-L", "SSP-R", "DSP-R", "SSP-L", "DSP-L",
                     "SSP-R", "DSP-L", "DSP-L"]
    left_step = plan.segments[3:5]  # first full step: the left foot swings
    t1, t2, t4 = left_step[0].start_s, left_step[0].end_s, left_step[1].end_s
    assert (t2 - t1, t4 - t1) == pytest.approx((0.4 * 25.0, 25.0))  # T_DSP, T_step


def _at(plan, name, t, nu=0):
    return float(plan.channel(name, np.array([t]), nu)[0, 0])


def test_swing_foot_and_waist_knots(seed_plan):
    p, plan = seed_plan
    g = default_geometry()
    L, T = p.step_length_m, p.step_time_s
    t1 = plan.segments[3].start_s
    t2, t3, t4 = t1 + 0.4 * T, t1 + 0.6 * T, t1 + T
    right_toe_x = 0.5 * L  # after the start half step
    # eq. 6.9 (mirrored: the left foot swings, origin at the right toe), G2 at t4
    assert _at(plan, "left_ankle_x", t2) == pytest.approx(right_toe_x - g.l_at_m - L / 2, abs=TOL)
    assert _at(plan, "left_ankle_x", t3) == pytest.approx(
        right_toe_x - g.l_at_m - L / 2 + p.max_length_fraction * L, abs=TOL)
    assert _at(plan, "left_ankle_x", t4) == pytest.approx(right_toe_x - g.l_at_m + L / 2, abs=TOL)
    # eq. 6.10-6.11
    assert _at(plan, "left_ankle_z", t3) == pytest.approx(p.ankle_height_max_m, abs=TOL)
    for t in (t2, t3, t4):
        assert _at(plan, "left_ankle_x", t, 1) == pytest.approx(0.0, abs=1e-9)
        assert _at(plan, "left_ankle_z", t, 1) == pytest.approx(0.0, abs=1e-9)
    # eq. 6.19: waist over the support (right) foot by y_t beyond mid-feet; 6.16 x_t ahead
    assert _at(plan, "waist_y", t2) == pytest.approx(-p.torso_y_m, abs=TOL)
    assert _at(plan, "waist_y", t1) == pytest.approx(p.torso_y_m, abs=TOL)
    assert _at(plan, "waist_x", t2) == pytest.approx(right_toe_x - g.l_at_m + p.torso_x_m,
                                                     abs=TOL)
    # eq. 6.12-6.13
    assert _at(plan, "waist_z", t1) == pytest.approx(p.torso_height_min_m, abs=TOL)
    assert _at(plan, "waist_z", t2) == pytest.approx(p.torso_height_max_m, abs=TOL)
    assert _at(plan, "waist_z", t2, 1) == pytest.approx(0.0, abs=1e-9)
    # eq. 6.14-6.15 mirrored: yaw goes from +theta to -theta in the left step
    assert _at(plan, "pelvis_yaw", t2) == pytest.approx(p.pelvis_yaw_deg * DEG, abs=TOL)
    assert _at(plan, "pelvis_yaw", t4) == pytest.approx(-p.pelvis_yaw_deg * DEG, abs=TOL)
    # eq. 6.6-6.7: the swing-side arm from offset - A to offset + A
    A, off = p.arm_amplitude_deg * DEG, p.arm_offset_deg * DEG
    assert _at(plan, "left_arm", t1) == pytest.approx(off - A, abs=TOL)
    assert _at(plan, "left_arm", t4) == pytest.approx(off + A, abs=TOL)
    assert _at(plan, "right_arm", t4) == pytest.approx(off - A, abs=TOL)


def test_supporting_feet_do_not_move(seed_plan):
    p, plan = seed_plan
    for sg in plan.segments:
        t = np.linspace(sg.start_s, sg.end_s, 50)
        s = plan.sample(t)
        on_ground = ("right", "left") if sg.phase.is_double_support else (sg.phase.side,)
        for side in on_ground:
            pos = s.sole_position_m[side][:, 0]
            assert np.ptp(pos, axis=0).max() < 1e-12, (sg, side)
            assert np.abs(pos[:, 2]).max() < 1e-12


def test_ik_reproduces_the_commanded_feet():
    p = load_preset("static")
    plan = build_task(p, steps=1)
    t = plan.sample_times(rate_hz=2.0)
    s = plan.sample(t)
    flat = lambda a: a[:, 0]  # noqa: E731
    res = InverseKinematics().solve(
        flat(s.pelvis_position_m), flat(s.pelvis_rotation), flat(s.sole_position_m["right"]),
        flat(s.foot_rotation["right"]), flat(s.sole_position_m["left"]),
        flat(s.foot_rotation["left"]), torso_rotation=flat(s.torso_rotation),
        arms_rad=flat(s.arms_rad), check=True)
    st = BatchKinematics().evaluate(res.q_rad, flat(s.pelvis_position_m),
                                    flat(s.pelvis_rotation))
    for side in ("right", "left"):
        # closed-form IK + independent FK: agreement to float64 rounding of the chain
        assert np.allclose(st.sole_position_m[side], flat(s.sole_position_m[side]), atol=1e-9)
        assert np.allclose(st.sole_rotation[side], flat(s.foot_rotation[side]), atol=1e-9)
    torso = BatchKinematics().link_names.index("torso")
    assert np.allclose(st.link_rotation[:, torso], flat(s.torso_rotation), atol=1e-9)
