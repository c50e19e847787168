"""SDO commissioning from the run's amplifier config, and the run's SimConfig for the
emulation process."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import pytest

from aaubot.errors import ConfigError
from aaubot.platform.can.commissioning import Commissioning, commissioning_from_amplifier
from aaubot.platform.can.epos_emulator import (
    AmplifierDemand,
    PositionRegulatorGains,
    VelocityRegulatorGains,
)
from aaubot.platform.servers.emulation import LockstepEmulation
from aaubot.platform.servers.simspec import SimSpec
from aaubot.robotio.interface import AmplifierMode
from aaubot.sim.amplifier import PositionGains
from aaubot.sim.robot import VirtualRobot
from aaubot.walk.config import build_tree, sim_config


def test_walk_amplifier_config_commissions_exactly():
    cfg, _ = sim_config(build_tree({}))
    c = commissioning_from_amplifier(cfg.amplifier)
    # seed Table 7.1 and the velocity cascade's 0.4 A/(rad/s), 10 A/rad (control.amplifier)
    assert c.position_gains == PositionRegulatorGains(100, 10, 200, 1600, 1000)
    assert c.velocity_gains == VelocityRegulatorGains(400, 10000)
    assert c.max_following_error_qc == 2000
    assert Commissioning.from_json(c.to_json()) == c
    with pytest.raises(ConfigError, match="0x60FB.1"):
        commissioning_from_amplifier(replace(cfg.amplifier,
                                             position_gains=PositionGains(p_gain=100.5)))
    with pytest.raises(ConfigError, match="0x60F9.1"):
        commissioning_from_amplifier(replace(cfg.amplifier, velocity_gains=replace(
            cfg.amplifier.velocity_gains, kp_a_per_rad_s=0.4004)))


def test_sim_overrides_reach_the_emulated_robot():
    tree = build_tree({"sim.mass_scale": "1.1", "sim.noise.current_a": "0.01",
                       "sim.seed": "7", "sim.floor_friction": "0.6"})
    cfg, desc = sim_config(tree)
    spec = SimSpec.from_json(SimSpec(cfg, desc, 0.6).to_json())
    assert spec.config == cfg and spec.desc == desc and spec.floor_friction == 0.6
    robot = spec.build_robot()
    assert robot.config.seed == 7 and robot.config.noise.current_a == 0.01
    assert robot.model.geom_friction[robot.index.floor_geom, 0] == 0.6
    assert robot.desc.links[0].inertial.mass_kg == pytest.approx(
        1.1 * VirtualRobot().desc.links[0].inertial.mass_kg, rel=1e-12)


def test_commissioned_gains_become_the_virtual_amplifiers():
    robot = VirtualRobot()
    emu = SimpleNamespace(robot=robot, _commissioned=[None] * 23)
    d = AmplifierDemand(True, AmplifierMode.VELOCITY,
                        gains=PositionRegulatorGains(120, 11, 210, 1500, 900),
                        velocity_gains=VelocityRegulatorGains(400, 10000))
    LockstepEmulation._apply_commissioning(emu, [d] + [None] * 22)
    amp = robot.amplifiers[0]
    assert amp.config.velocity_gains.kp_a_per_rad_s == 0.4
    assert amp.config.velocity_gains.ki_a_per_rad == 10.0
    g = amp.config.position_gains
    assert (g.p_gain, g.i_gain, g.d_gain) == (120.0, 11.0, 210.0)
    assert amp._kp == g.kp_ma_per_qc  # the regulator uses them
    assert robot.amplifiers[1].config.velocity_gains.kp_a_per_rad_s == 0.02  # untouched
