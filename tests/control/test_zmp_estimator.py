"""ZMP estimator (seed eq. 7.43-7.45, derived for a sensor above the sole: K5)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aaubot.control.zmp_estimator import G_VEC, foot_cop

finite = st.floats(-1.0, 1.0, allow_nan=False)


def fts_wrench(cop, f_ground, tau_z, s, c, m):
    """Forward model: the FTS wrench (foot on leg, world axes, about s) for a floor force
    f_ground at cop (z = 0) with free moment tau_z and the foot's weight at c."""
    w = m * G_VEC
    # foot equilibrium: ground + gravity + (leg on foot) = 0, leg on foot = -(F_s, M_s)
    F_s = f_ground + w
    M_s = np.cross(cop - s, f_ground) + np.array([0, 0, tau_z]) + np.cross(c - s, w)
    return F_s, M_s


@settings(max_examples=200, deadline=None)
@given(px=finite, py=finite, fx=finite, fy=finite, fz=st.floats(50.0, 800.0), tz=finite,
       sz=st.floats(0.02, 0.2), m=st.floats(0.0, 5.0))
def test_cop_is_recovered_from_the_sensor_wrench(px, py, fx, fy, fz, tz, sz, m):
    s = np.array([0.3 * px, 0.2 * py, sz])
    cop = s[:2] + np.array([0.1 * px, 0.05 * py])
    c = s + np.array([-0.02, 0.01, -0.03])
    F, M = fts_wrench(np.array([*cop, 0.0]), np.array([100 * fx, 100 * fy, fz]), 5 * tz, s, c, m)
    est, fn = foot_cop(F, M, s, c, m)
    np.testing.assert_allclose(est, cop, atol=1e-9)  # exact algebra, rounding only
    assert fn == pytest.approx(fz, rel=1e-12)


def test_the_seeds_eq_7_43_takes_the_wrong_moment():
    # Flat foot, no horizontal force: the CoP 5 cm ahead of the sensor shows as a moment
    # about y (M_y = -0.05 F_z), not about x; eq. 7.43's l_x = M_x / F_z would say 0.
    s = np.array([0.0, 0.0, 0.06])
    F, M = fts_wrench(np.array([0.05, 0.0, 0.0]), np.array([0, 0, 300.0]), 0.0, s, s, 0.0)
    assert M[0] / F[2] == pytest.approx(0.0, abs=1e-12)
    assert -M[1] / F[2] == pytest.approx(0.05, abs=1e-12)
    assert foot_cop(F, M, s, s, 0.0)[0][0] == pytest.approx(0.05, abs=1e-12)


def test_horizontal_force_term_of_the_sensor_height():
    # A 100 N push along x on the sole 6 cm below the sensor tilts the moment by 6 N m:
    # ignoring the height would put the CoP 100 * 0.06 / 600 = 1 cm off.
    s = np.array([0.0, 0.0, 0.06])
    F, M = fts_wrench(np.array([0.0, 0.0, 0.0]), np.array([100.0, 0, 600.0]), 0.0, s, s, 0.0)
    assert -M[1] / F[2] == pytest.approx(0.01, abs=1e-12)
    assert foot_cop(F, M, s, s, 0.0)[0][0] == pytest.approx(0.0, abs=1e-12)


def test_estimator_against_the_virtual_robot_standing():
    from aaubot.control.estimation import BodyStateEstimator
    from aaubot.control.reference import weight_shift
    from aaubot.control.zmp_estimator import ZmpEstimator
    from aaubot.robotio.interface import AmplifierMode
    from aaubot.sim.robot import SimConfig, VirtualRobot, position_command
    from aaubot.sim.sensors import SensorNoise

    tr = weight_shift(shift_m=0.04, seconds=1.0, ramp_s=0.5)
    robot = VirtualRobot(SimConfig(noise=SensorNoise(), seed=3), tr.q_rad[0])
    est = BodyStateEstimator()
    est.reset(tr.q_rad[0])
    ze = ZmpEstimator(foot_mass_kg=est.foot_mass_kg)
    err = []
    for k in range(tr.n):
        robot.write(position_command(tr.q_rad[k], AmplifierMode.PROFILE_POSITION))
        robot.step()
        snap = robot.read()
        z = ze.update(snap, est.update(snap))
        gt = robot.ground_truth()
        if k > 25 and gt.zmp_m is not None:  # after the first 0.1 s on the floor
            err.append(z.zmp_m - gt.zmp_m[:2])
    rms = np.sqrt(np.mean(np.square(err), axis=0))
    # FTS noise 1 N / 0.05 N m (V4) over ~300 N per foot and 2-3 mm of foot slip that leg
    # odometry does not see: a few millimetres
    assert np.all(rms < 0.005), rms
