"""Scores: a known-answer standing case, limit and velocity checks, the seed's infeasible
best trajectory."""

import numpy as np
import pinocchio as pin
import pytest

from aaubot.gait.evaluate import Evaluator
from aaubot.gait.params import load_preset
from aaubot.gait.plan import build_task, plan_full
from aaubot.kinematics.model import RobotModel
from aaubot.robot.joints import Joint

DEG = np.pi / 180


@pytest.fixture(scope="module")
def evaluator():
    return Evaluator()


def test_standing_known_answer(evaluator):
    """Standing (first hold): GCoM from Pinocchio (an independent FK) and the margin to the
    rectangle that is the convex hull of two aligned feet."""
    p = load_preset("static")
    plan = build_task(p, steps=0)
    t = np.linspace(0.0, p.hold_time_s * 0.99, 5)
    e = evaluator.evaluate(plan, t, "gcom", with_toes=True)
    s = plan.sample(t)
    robot = RobotModel()
    q = robot.q_pin(e.q_rad[0, 0], pin.SE3(s.pelvis_rotation[0, 0],
                                           s.pelvis_position_m[0, 0]))
    com = robot.com_m(q)
    assert np.allclose(e.com_m[0, 0], com, atol=1e-9)  # numpy FK vs Pinocchio
    # not 0: Table 5.4's waist body CoM b_16 sits 38 mm right of the waist axis
    assert abs(com[1]) < 0.01
    f = evaluator.desc.foot
    heel = f.toe_joint_m[0] - f.heel_x_m
    half_y = p.foot_separation_m / 2 + f.sole_width_m / 2
    expected = min(com[0] + heel, f.toe_length_m - com[0], half_y - abs(com[1]))
    assert e.stability_margin_m[0] == pytest.approx(expected, abs=1e-9)
    assert e.feasible[0]


def test_joint_limit_excess_is_measured(evaluator):
    """Arms pass straight through the IK: offset 6 deg + amplitude 5 deg exceeds joint 18's
    +6 deg limit (Table 5.3) by exactly 5 deg."""
    p = load_preset("static", {"arm_offset_deg": 6.0, "arm_amplitude_deg": 5.0})
    plan = build_task(p, steps=1)
    t = plan.sample_times(per_step=20, step_time_s=p.step_time_s)
    e = evaluator.evaluate(plan, t)
    assert not e.joint_limits_ok[0] and not e.feasible[0]
    k18 = Joint.RIGHT_SHOULDER_PITCH.index
    assert e.joint_excess_rad[0, k18] == pytest.approx(5 * DEG, abs=1e-9)
    assert "joint 18" in e.reason(0) and "joint 19" in e.reason(0)


def test_velocity_check_matches_a_cubic_hermite(evaluator):
    """An arm swings -A..+A in one step as a cubic Hermite with zero end slopes: peak
    speed 1.5 * 2A / T_step.  Shortening the cycle until it passes 7.31 rad/s (Table 5.2)
    must flag the velocity limit."""
    A = 15 * DEG
    p = load_preset("static", {"cycle_time_s": 4.0, "arm_amplitude_deg": 15.0,
                               "hold_time_s": 0.0})
    plan = build_task(p, steps=2)
    t = plan.sample_times(rate_hz=1000.0)
    e = evaluator.evaluate(plan, t)
    qd18 = np.abs(e.qd_rad_s[:, 0, Joint.RIGHT_SHOULDER_PITCH.index]).max()
    # central differences at 1 ms on a cubic: error ~ dt^2 * q''' / 6, below 1e-5 rad/s
    assert qd18 == pytest.approx(1.5 * 2 * A / p.step_time_s, rel=1e-4)
    assert e.velocity_limits_ok[0]
    fast = load_preset("static", {"cycle_time_s": 0.4, "hold_time_s": 0.0})
    plan = build_task(fast, steps=2)
    e = evaluator.evaluate(plan, plan.sample_times(rate_hz=500.0))
    assert not e.velocity_limits_ok[0]
    assert e.worst_velocity_ratio[0] > 1.0 and "velocity limit" in e.reason(0)


def test_seed_best_trajectory_breaks_table_5_3():
    """The seed's Table 6.3 trajectory is stable (margin close to its 4.75 cm) but, as its
    Table 6.4 shows, breaks the ankle pitch limit of +-19 deg (and the arms', +6/-33)."""
    g = plan_full("seed-static", steps=1, rate_hz=5.0, with_energy=False)
    e = g.evaluation
    assert e.stability_margin_m[0] > 0.04  # seed: 0.0475 m with its own model
    assert not e.joint_limits_ok[0]
    exc = np.degrees(e.joint_excess_rad[0])
    for j in (Joint.RIGHT_ANKLE_PITCH, Joint.LEFT_ANKLE_PITCH, Joint.RIGHT_SHOULDER_PITCH):
        assert exc[j.index] > 1.0


def test_static_preset_is_feasible_with_the_seed_margin():
    """The goal of issue 5: margin >= 4.75 cm with every joint and velocity limit held."""
    g = plan_full("static", steps=2, rate_hz=25.0, with_energy=False)
    s = g.summary()
    assert s["feasible"], s["infeasible_because"]
    assert s["stability_margin_m"] >= 0.0475


def test_column_fk_equals_batch_kinematics(evaluator):
    """The evaluator's column-wise FK against the kinematics module's BatchKinematics."""
    from aaubot.kinematics.batch import BatchKinematics
    from aaubot.kinematics.rotations import rpy_to_matrix

    rng = np.random.default_rng(5)
    q = rng.uniform(-0.5, 0.5, (40, 19))
    p = rng.normal(size=(40, 3))
    R = rpy_to_matrix(*rng.uniform(-1, 1, (3, 40)))
    com, link_com, link_rot = evaluator.fk(q, p, R, links=True)
    st = BatchKinematics().evaluate(q, p, R)
    # identical arithmetic up to the order of float64 operations
    assert np.allclose(com, st.com_m, atol=1e-12)
    assert np.allclose(link_com, st.link_com_m, atol=1e-12)
    assert np.allclose(link_rot, st.link_rotation, atol=1e-12)
