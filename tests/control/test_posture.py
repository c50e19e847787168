"""Strategy-B posture control and the dual-motor load sharing (seed 7.3.1, K2, K3)."""

import numpy as np
import pytest

from aaubot.control.posture import (
    MASTER,
    SLAVE,
    ImbalanceMeter,
    LoadSharingMethod,
    PostureConfig,
    PostureController,
    PostureMode,
)
from aaubot.robot.joints import DUAL_MOTOR, N_JOINTS
from aaubot.robot.wiring import MOTORS_BY_INDEX, N_MOTORS
from aaubot.robotio.interface import AmplifierMode


def arrays():
    return (np.zeros(N_MOTORS, int), np.zeros(N_MOTORS), np.zeros(N_MOTORS), np.zeros(N_MOTORS))


def test_master_and_slave_are_the_two_motors_of_each_dual_joint():
    for m, s, j in zip(MASTER, SLAVE, DUAL_MOTOR, strict=True):
        assert MOTORS_BY_INDEX[m].joint == j == MOTORS_BY_INDEX[s].joint
        assert (MOTORS_BY_INDEX[m].unit, MOTORS_BY_INDEX[s].unit) == (1, 2)


def test_slave_current_follows_the_master_through_the_low_pass():
    period, tau = 0.004, 0.008
    pc = PostureController(PostureConfig(sharing=LoadSharingMethod.MASTER_SLAVE,
                                         slave_filter_time_constant_s=tau), period)
    mode, pos, vel, cur = arrays()
    i_meas = np.zeros(N_MOTORS)
    i_meas[MASTER] = 2.0
    q = np.zeros(N_JOINTS)
    pc.update(q, q, q, i_meas, mode, pos, vel, cur)
    a = period / (tau + period)
    np.testing.assert_allclose(cur[SLAVE], a * 2.0, rtol=1e-12)  # first step of the filter
    for _ in range(100):
        pc.update(q, q, q, i_meas, mode, pos, vel, cur)
    np.testing.assert_allclose(cur[SLAVE], 2.0, rtol=1e-9)  # 100 time constants: converged
    assert np.all(mode[SLAVE] == int(AmplifierMode.CURRENT))
    assert np.all(mode[MASTER] == int(AmplifierMode.POSITION))


def test_velocity_cascade_command():
    pc = PostureController(PostureConfig(mode=PostureMode.VELOCITY,
                                         velocity_loop_gain_per_s=40.0))
    mode, pos, vel, cur = arrays()
    q_ref, qd_ref, q = np.full(N_JOINTS, 0.1), np.full(N_JOINTS, 0.5), np.zeros(N_JOINTS)
    pc.update(q_ref, qd_ref, q, np.zeros(N_MOTORS), mode, pos, vel, cur)
    np.testing.assert_allclose(vel[MASTER], 0.5 + 40.0 * 0.1)
    assert np.all(mode[MASTER] == int(AmplifierMode.VELOCITY))


def test_single_motor_and_both_position_methods():
    mode, pos, vel, cur = arrays()
    q = np.zeros(N_JOINTS)
    PostureController(PostureConfig(sharing=LoadSharingMethod.SINGLE_MOTOR)).update(
        q, q, q, np.zeros(N_MOTORS), mode, pos, vel, cur)
    assert np.all(mode[SLAVE] == int(AmplifierMode.DISABLED))
    PostureController(PostureConfig(sharing=LoadSharingMethod.BOTH_POSITION)).update(
        q, q, q, np.zeros(N_MOTORS), mode, pos, vel, cur)
    assert np.all(mode[SLAVE] == int(AmplifierMode.POSITION))


def test_imbalance_meter_on_known_currents():
    meter = ImbalanceMeter(0.004, window_s=0.2, floor_fraction=0.1)
    i = np.zeros(N_MOTORS)
    i[MASTER] = 3.0
    i[SLAVE] = 1.0
    for _ in range(50):  # one window
        meter.update(i)
    assert meter.max_imbalance == pytest.approx(0.5)  # |3 - 1| / (3 + 1)
    meter.reset()
    i[SLAVE] = 3.0
    for _ in range(50):
        meter.update(i)
    assert meter.max_imbalance == pytest.approx(0.0)
    meter.reset()
    i[:] = 0.0
    i[MASTER] = 0.1  # below the floor (10 % of 2 x 10 A): judged against 2 A
    for _ in range(50):
        meter.update(i)
    assert meter.max_imbalance == pytest.approx(0.05)


@pytest.mark.parametrize("method, low, high", [("master_slave", 0.0, 0.1),
                                               ("single_motor", 0.9, 1.0)])
def test_load_sharing_on_the_virtual_robot_standing(method, low, high):
    """1 s standing (weight shifting 3 cm) in the velocity cascade: with master/slave the
    two motors of every dual joint carry the same mean current to within 10 %; the seed's
    single-motor fallback is one motor alone (imbalance ~1)."""
    from aaubot.control.config import control_config
    from aaubot.control.loop import ControlLoop
    from aaubot.control.reference import weight_shift
    from aaubot.control.strategy_b import StrategyB
    from aaubot.control.supervisor import Supervisor
    from aaubot.sim.robot import VirtualRobot
    from aaubot.walk.config import build_tree, sim_config

    tree = build_tree({"control.load_sharing.method": method})
    cfg, _ = sim_config(tree)
    tr = weight_shift(shift_m=0.03, seconds=1.0, ramp_s=0.5)
    robot = VirtualRobot(cfg, tr.q_rad[0])
    ctl = StrategyB(tree["control"])
    loop = ControlLoop(robot, ctl, Supervisor(), tr)
    loop.reset()
    meter = ImbalanceMeter(0.004, 0.2, 0.1)
    loop.run(on_tick=lambda k, s, c: meter.update(s.motor_current_a))
    assert not loop.supervisor.tripped
    assert low <= meter.max_imbalance <= high, meter.max_imbalance
    assert control_config()["load_sharing"]["method"] == "master_slave"  # the default
