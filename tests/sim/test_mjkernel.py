"""The compiled period and sensor kernels equal the Python loop and the numpy sensor
models bit for bit (same MuJoCo calls, same IEEE operations in the same order)."""

import numpy as np
import pytest

from aaubot.sim import mjkernel
from aaubot.sim.epos_regulator import I_DEM
from aaubot.sim.robot import VirtualRobot, position_command, torque_command

pytestmark = pytest.mark.skipif(not mjkernel.AVAILABLE,
                                reason="numba or libmujoco not loadable: nothing to compare")


def _run(monkeypatch, compiled: bool, periods: int = 40):
    monkeypatch.setattr(mjkernel, "AVAILABLE", compiled)
    robot = VirtualRobot()
    q, snaps = [], []
    for k in range(periods):
        cmd = position_command(np.radians(np.full(19, 3.0)) * (k > 5)) if k < 25 else \
            torque_command(np.full(19, 2.0))
        robot.write(cmd)
        robot.step()
        if k % 2 == 0:  # a read in between: the next step's forward skips pos/vel
            s = robot.read()
            snaps.append(np.concatenate([
                s.joint_position_rad, s.joint_velocity_rad_s, s.joint_absolute_rad,
                s.motor_current_a, s.fts_right.force_n, s.fts_right.moment_nm,
                s.fts_left.force_n, s.fts_left.moment_nm, s.imu.orientation_wxyz,
                s.imu.rate_of_turn_rad_s, s.imu.acceleration_m_s2]))
        q.append(np.concatenate([robot.data.qpos, robot.data.qvel]))
    return np.array(q), np.array(snaps), robot.regulator.x.copy()


def test_compiled_period_and_sensors_equal_python_bit_for_bit(monkeypatch):
    fast = _run(monkeypatch, True)
    slow = _run(monkeypatch, False)
    for a, b in zip(fast, slow, strict=True):
        assert np.array_equal(a, b, equal_nan=True)
    # the run did something: joints moved by degrees, the toes read NaN (no encoder)
    assert np.ptp(fast[0][:, 7:26], axis=0).max() > np.radians(1.0)
    assert np.isnan(fast[1][0, :19]).sum() == 2


def test_sensor_kernel_rounds_half_to_even_like_numpy():
    robot = VirtualRobot()
    z = np.random.default_rng(1).standard_normal(82)
    ref = robot._sensor_numpy(z)
    out = robot._sensor_kernel(z)
    assert np.array_equal(out[:19], ref[0], equal_nan=True)
    assert np.array_equal(out[57:80], ref[3])
    # a current on a half mA rounds to even, as np.round does
    robot.regulator.x[I_DEM] = 0.0025
    out = robot._sensor_kernel(np.zeros(82))
    assert np.all(out[57:80] == np.round(0.0025 * 1000.0) / 1000.0)



def test_floor_contacts_kernel_equals_mj_contact_force_bit_for_bit(monkeypatch):
    robot = VirtualRobot()
    robot.write(position_command(np.radians(np.full(19, 2.0))))
    for _ in range(30):
        robot.step()
    fast = robot.contact_forces()
    monkeypatch.setattr(mjkernel, "AVAILABLE", False)
    robot._fresh = False  # recompute the same state's forward: the same contacts
    slow = robot.contact_forces()
    for side in ("right", "left"):
        assert len(fast[side]) == len(slow[side]) > 0
        for (pa, fa), (pb, fb) in zip(fast[side], slow[side], strict=True):
            assert np.array_equal(pa, pb) and np.array_equal(fa, fb)
    # the floor carries the robot: the normal forces add up to its weight within 5 %
    fz = sum(f[2] for s in ("right", "left") for _, f in fast[s])
    weight = -robot.model.opt.gravity[2] * robot.model.body_subtreemass[0]
    assert abs(fz - weight) < 0.05 * weight


def test_write_kernel_sets_the_same_setpoints_and_refuses_the_same(monkeypatch):
    from aaubot.robotio.interface import CommandSet

    rng = np.random.default_rng(5)
    valid = np.array([-3, -2, -1, 0, 1, 3])
    fast, slow = VirtualRobot(), VirtualRobot()
    for _ in range(20):  # random modes and set-points
        modes = rng.choice(valid, 23)
        pos = rng.normal(0, 0.3, 23)
        cmd = CommandSet(modes, pos, rng.normal(0, 2, 23), rng.normal(0, 1, 23))
        monkeypatch.setattr(mjkernel, "AVAILABLE", True)
        fast.write(cmd)
        monkeypatch.setattr(mjkernel, "AVAILABLE", False)
        slow.write(cmd)
        assert np.array_equal(fast.regulator.x, slow.regulator.x, equal_nan=True)
    # a set-point turned non-finite after CommandSet checked it: both paths refuse it
    bad = CommandSet(np.full(23, -1), np.zeros(23), np.zeros(23), np.zeros(23))
    bad.position_rad[4] = np.inf
    for compiled in (True, False):
        monkeypatch.setattr(mjkernel, "AVAILABLE", compiled)
        with pytest.raises(ValueError, match=fast._slots[4].name + ": position target"):
            fast.write(bad)
