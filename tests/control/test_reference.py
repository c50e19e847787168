"""Reference trajectories: frames, test references (standing, steps, sway, weight shift)."""

import numpy as np
import pytest

from aaubot.control.reference import Trajectory, standing, step_test, sway_step, weight_shift
from aaubot.dynamics.phases import SupportPhase
from aaubot.errors import ConfigError
from aaubot.kinematics.batch import BatchKinematics
from aaubot.robot.description import DEG


def test_sway_keeps_both_soles_flat_where_they_are():
    tr = sway_step(5 * DEG, seconds=3.0)
    bk = BatchKinematics()
    before, after = bk.on_support(tr.q_rad[:1], "left"), bk.on_support(tr.q_rad[-1:], "left")
    np.testing.assert_allclose(after.sole_position_m["right"], before.sole_position_m["right"],
                               atol=1e-12)  # the parallelogram: exact geometry
    np.testing.assert_allclose(after.sole_rotation["right"][0], np.eye(3), atol=1e-12)
    assert tr.q_rad[-1, 1] == pytest.approx(5 * DEG)  # theta_2, the seed's stepped joint
    # the GCoM moves sideways with the pelvis (about 0.7 m * sin 5 deg of the legs' mass)
    assert abs(tr.gcom_m[-1, 1] - tr.gcom_m[0, 1]) > 0.03


def test_step_test_steps_one_joint_at_the_given_time():
    tr = step_test(19, 5 * DEG, seconds=4.0, t_step_s=2.0)
    k = int(round(2.0 / tr.period_s))
    assert tr.q_rad[k - 1, 18] == 0.0 and tr.q_rad[k, 18] == pytest.approx(5 * DEG)
    assert np.count_nonzero(tr.q_rad[-1]) == 1 and np.all(tr.qd_rad_s == 0.0)


def test_weight_shift_moves_the_gcom_over_the_left_foot_and_back():
    tr = weight_shift(shift_m=0.05, seconds=4.0, ramp_s=1.0)
    mid = tr.gcom_m[tr.n // 2, 1]
    assert mid - tr.gcom_m[0, 1] > 0.03  # pelvis 5 cm left: the GCoM follows most of it
    assert tr.gcom_m[-1, 1] == pytest.approx(tr.gcom_m[0, 1], abs=1e-9)


def test_plan_frame_offset_puts_the_start_gcom_on_the_model():
    q = np.zeros((5, 19))
    plan_gcom = np.tile([0.5, 0.3], (5, 1))
    tr = Trajectory.from_arrays(0.004, q, zmp_m=plan_gcom, gcom_m=plan_gcom,
                                phases=["DSP-L"] * 5)
    model = standing(0.016)
    np.testing.assert_allclose(tr.gcom_m[0], model.gcom_m[0], atol=1e-12)
    np.testing.assert_allclose(tr.zmp_m, tr.gcom_m, atol=1e-12)


def test_sample_holds_the_last_row_and_touchdowns():
    ph = ["DSP-L"] * 3 + ["SSP-R"] * 3 + ["DSP-R"] * 3
    tr = Trajectory.from_arrays(0.004, np.zeros((9, 19)), phases=ph, frame="robot")
    assert list(tr.touchdown_ticks()) == [6]
    assert tr.sample(100).phase is SupportPhase.DSP_R and np.all(tr.sample(100).qd_rad_s == 0)


def test_bad_trajectories_are_rejected():
    with pytest.raises(ConfigError):
        Trajectory.from_arrays(0.004, np.full((3, 19), np.nan), frame="robot")
    with pytest.raises(ConfigError):
        Trajectory.from_arrays(0.004, np.zeros((3, 18)), frame="robot")
