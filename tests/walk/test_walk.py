"""`aaubot walk`: a short static walk that must not fall, its summary and artefacts."""

import json

import numpy as np
import pytest

from aaubot.cli import main
from aaubot.dynamics.phases import SupportPhase
from aaubot.errors import ConfigError
from aaubot.gait.params import load_preset
from aaubot.walk.commands import SUMMARY_KEYS
from aaubot.walk.runner import Push, WalkOptions, run_walk


@pytest.fixture(scope="module")
def short_walk(tmp_path_factory):
    out = tmp_path_factory.mktemp("walk")
    res = run_walk(WalkOptions(gait="static-fast", steps=2, out=out, video=False,
                               progress=False))
    return res, out


@pytest.mark.slow
def test_short_static_walk_does_not_fall(short_walk):
    res, _ = short_walk
    s = res.summary
    assert not s["fell"]
    assert s["steps_completed"] == 2
    assert s["details"]["touchdowns_completed"] == s["details"]["touchdowns_planned"] == 4
    assert s["distance_m"] == pytest.approx(0.15, abs=0.02)  # 2 x 0.10 m + 2 half steps /2
    # Goals of the issue for strategy B (the seed's figures): joint RMS <= 1 deg, ZMP inside
    # the support polygon at every tick
    assert s["joint_tracking_rms_deg"] < 1.0
    assert s["zmp_inside_support_fraction"] == 1.0
    # the FTS estimate against the simulator's CoP: millimetres (noise 1 N, 0.05 N m; V4)
    assert max(s["zmp_estimate_rms_error_m"]) < 0.005
    assert s["phase_observer_accuracy"] > 0.9
    assert 0.0 <= s["dual_motor_max_imbalance"] < 0.25
    assert s["details"]["supervisor_trips"] == []
    # steady_speed_m_s, computed independently from the logged truth: the toe midpoint's x
    # where the logged plan phase enters double support after a single support (the start
    # half step's touchdown and the second full step's), over the time between those rows
    ph = [SupportPhase(int(v)) for v in res.log.phase_plan[: res.log.n]]
    td = [k for k in range(1, len(ph))
          if ph[k].is_double_support and not ph[k - 1].is_double_support]
    mid = res.log.toe_x[: res.log.n].mean(axis=1)
    t = res.log.time_s[: res.log.n]
    expect = (mid[td[2]] - mid[td[0]]) / (t[td[2]] - t[td[0]])
    # the same rows give the same number up to rounding; the logged sim time and tick count
    # agree to float precision
    assert s["steady_speed_m_s"] == pytest.approx(expect, rel=1e-6)
    # and the walk's speed is the plan's l_step / T_cycle within 15 %: the feet land where
    # planned to about a centimetre over the 2 steps' 0.10 m of midpoint travel
    g = load_preset("static-fast")
    plan_speed = g.speed_m_s
    assert s["steady_speed_m_s"] == pytest.approx(plan_speed, rel=0.15)


@pytest.mark.slow
def test_summary_file_and_artefacts(short_walk):
    res, out = short_walk
    doc = json.loads((out / "summary.json").read_text())
    for k in SUMMARY_KEYS:
        assert k in doc
    assert (out / "fig8_2_joints.png").stat().st_size > 10_000
    assert (out / "fig8_3_zmp.png").stat().st_size > 10_000
    assert doc["artefacts"]["mp4"] is None and "mp4_skipped" in doc["artefacts"]


@pytest.mark.slow
def test_mcap_log_reads_back_with_schemas(short_walk):
    from mcap.reader import make_reader

    _, out = short_walk
    topics, n = {}, 0
    with (out / "walk.mcap").open("rb") as fh:
        reader = make_reader(fh)
        for schema, channel, message in reader.iter_messages():
            if channel.topic in ("/tf", "/robot_description") or \
                    channel.topic.startswith("/scene/"):  # Foxglove's schemas: tests/viz
                continue
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            topics.setdefault(channel.topic, json.loads(message.data))
            n += 1
    assert set(topics) == {"/joint_states", "/commands", "/fts", "/imu", "/zmp", "/phase"}
    assert len(topics["/joint_states"]["true_rad"]) == 19
    assert topics["/phase"]["plan"] in ("DSP-R", "DSP-L")
    assert n > 1000


def test_steady_speed_leaves_out_the_half_steps():
    """steady_speed_m_s on a synthetic log: the toe midpoint creeps at 0.05 m/s while the
    robot stands and in the half steps, and moves at 0.4 m/s between the touchdown that ends
    the start half step (row 100) and the last full step's (row 300); the figure is that
    0.4 m/s (exact up to rounding), uses only completed steps and is None without one."""
    from types import SimpleNamespace

    from aaubot.walk.summary import steady_speed

    dt, n = 0.004, 400
    t = np.arange(n) * dt
    x = np.where(t < 0.4, 0.05 * t, 0.02 + 0.4 * (t - 0.4))
    x = np.where(t > 1.2, x[300] + 0.05 * (t - 1.2), x)
    log = SimpleNamespace(n=n, toe_x=np.stack([x - 0.1, x + 0.1], axis=1))
    td = np.array([100, 200, 300, 380])  # start half step, 2 full steps, stop half step
    assert steady_speed(log, td, 2, dt) == pytest.approx(0.4, rel=1e-9)
    assert steady_speed(log, td, 1, dt) == pytest.approx(0.4, rel=1e-9)
    assert steady_speed(log, td, 0, dt) is None


def test_push_parsing():
    assert Push.parse("30@2.5") == Push(30.0, 2.5, 0.0)
    assert Push.parse("12@1:-y") == Push(12.0, 1.0, -90.0)
    assert Push.parse("5@0:45") == Push(5.0, 0.0, 45.0)
    for bad in ("30", "x@1", "3@1:up", "-1@2"):
        with pytest.raises(ConfigError):
            Push.parse(bad)


def test_platform_backend_without_emulation_is_an_error(capsys):
    rc = main(["walk", "--backend", "platform", "--gait", "static-fast", "--steps", "0",
               "--quiet"])
    assert rc == 2
    assert "--emulate" in capsys.readouterr().err


def test_unknown_set_key_is_an_error(capsys):
    rc = main(["walk", "--set", "control.torso.nope=1", "--quiet"])
    assert rc == 2 and "control.torso.nope" in capsys.readouterr().err


def test_sim_overrides_reach_the_virtual_robot():
    from aaubot.sim.robot import VirtualRobot
    from aaubot.walk.config import apply_floor_friction, build_tree, sim_config

    tree = build_tree({"sim.mass_scale": "1.1", "sim.noise.fts_force_n": "2.5",
                       "sim.floor_friction": "0.3", "control.amplifier.velocity_kp_a_per_rad_s":
                       "0.3"})
    cfg, desc = sim_config(tree)
    assert cfg.noise.fts_force_n == 2.5 and cfg.amplifier.velocity_gains.kp_a_per_rad_s == 0.3
    assert desc.total_mass_kg == pytest.approx(1.1 * 68.46, abs=0.01)
    robot = VirtualRobot(cfg, desc=desc)
    apply_floor_friction(robot, 0.3)
    assert robot.model.geom_friction[robot.index.floor_geom, 0] == 0.3
    assert np.sum(robot.model.body_mass) == pytest.approx(desc.total_mass_kg, rel=1e-6)


def test_robot_limits_reading_holds_for_the_whole_walk(monkeypatch):
    """``--set robot.limits=literal`` makes every description of the walk (plan, IK,
    controllers, supervisor, simulator) the literal Table 5.3 one; the default is the
    kinematic reading (D10); a bad value is a one-line error."""
    import aaubot.walk.runner as runner
    from aaubot.robot.description import LimitsReading, default_description
    from aaubot.walk.config import build_tree

    seen = []
    monkeypatch.setattr(runner, "_run_walk", lambda opts, tree, gc: seen.append(
        (tree["robot"]["limits"], default_description().limits_reading)))
    run_walk(WalkOptions(gait="stand", assignments={"robot.limits": "literal"}))
    run_walk(WalkOptions(gait="stand"))
    assert seen == [("literal", LimitsReading.LITERAL), ("kinematic", LimitsReading.KINEMATIC)]
    assert default_description().limits_reading is LimitsReading.KINEMATIC  # restored
    with pytest.raises(ConfigError, match="kinematic, literal"):
        build_tree({"robot.limits": "swapped"})


def test_preset_controller_settings_apply_before_set():
    """A gait preset's [control.<section>] tables are the walk's controller defaults
    (dynamic: waist in the posture loops, K12, the ZMP PI off, K13, strategy A's KA5, KA6,
    KA8; every walking gait: strategy A's flat-feet double support, KA1); --set still wins;
    the standing tests keep the plain defaults."""
    from aaubot.walk.config import build_tree
    from aaubot.walk.runner import gait_preset_control

    pc = gait_preset_control("dynamic")
    assert pc == {"strategy_a.dsp_model": "flat_feet", "torso.enabled": False,
                  "zmp_pi.enabled": False, "strategy_a.dynamic_feedforward": True,
                  "strategy_a.ssp_r_scale": 0.3, "strategy_a.support_ankle_r_scale": 30.0}
    assert build_tree({}, pc)["control"]["torso"]["enabled"] is False
    assert build_tree({"control.torso.enabled": "true"}, pc)["control"]["torso"]["enabled"]
    assert build_tree({}, gait_preset_control("stand"))["control"]["strategy_a"][
        "dsp_model"] == "blend"


@pytest.mark.slow
def test_short_dynamic_walk_does_not_fall():
    """Two steps of the 0.3 m/s preview gait (the fastest feasible one for the corrected
    hips, docs/gait.md) under strategy B with the preset's controller settings: no fall, no
    supervisor trip, every planned touchdown made.  Joint tracking below 0.5 deg RMS
    (measured 0.16 deg over 20 steps; the bound leaves room for the shorter walk's start
    transient) and the ZMP inside the support polygon on >= 90 % of ticks (measured 97.2 %
    over 20 steps)."""
    r = run_walk(WalkOptions(gait="dynamic", steps=2, video=False, plots=False, mcap=False,
                             progress=False))
    s = r.summary
    assert not s["fell"] and s["steps_completed"] == 2
    assert s["details"]["supervisor_trips"] == []
    assert s["details"]["touchdowns_completed"] == s["details"]["touchdowns_planned"]
    assert s["joint_tracking_rms_deg"] < 0.5
    assert s["zmp_inside_support_fraction"] >= 0.9
