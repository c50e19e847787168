"""Issue 16, the parts without processes: robot configuration, homing statistics, the
encoder-potentiometer watch, the potentiometer fit, EPOS homing method 35."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aaubot.errors import ConfigError
from aaubot.platform.config import (
    DEFAULT_CONFIG_PATH,
    SEED_DEG_PER_STEP,
    default_config,
    load_config,
)
from aaubot.platform.homing import check_readings, read_potentiometers, robust_mean
from aaubot.robot.description import default_description
from aaubot.robot.joints import ACTUATED, Joint


def test_checked_in_config_is_the_seed_and_loads():
    """robot.toml is generated from Table K.1 / C5 / eq. 3.2 (and stays so)."""
    assert DEFAULT_CONFIG_PATH.read_text(encoding="utf-8") == default_config().to_toml()
    cfg = load_config()
    assert len(cfg.motors) == 23 and len(cfg.potentiometers) == 17
    assert cfg.pot(Joint.LEFT_KNEE_PITCH).deg_per_step == pytest.approx(100 / 1024)


def test_config_refuses_a_moved_node_and_a_missing_potentiometer(tmp_path):
    text = default_config().to_toml()
    bad = tmp_path / "moved.toml"
    # motor 0 (right ankle roll, node 2, bus 5) moved to bus 4
    bad.write_text(text.replace("index = 0\nname = \"right_ankle_roll\"\njoint = 2\nunit = 1\n"
                                "bus = 5", "index = 0\nname = \"right_ankle_roll\"\njoint = 2\n"
                                "unit = 1\nbus = 4", 1), encoding="utf-8")
    with pytest.raises(ConfigError, match="right_ankle_roll.*bus 4.*Table K.1.*bus 5"):
        load_config(bad)
    short = tmp_path / "short.toml"
    cut = text.index("[[potentiometer]]\njoint = 19")
    short.write_text(text[:cut], encoding="utf-8")
    with pytest.raises(ConfigError, match=r"no \[\[potentiometer\]\] for joints 19"):
        load_config(short)


def test_robust_mean_drops_a_spike_and_keeps_quantised_quiet_data():
    x = np.array([500, 501, 500, 499, 500, 501, 500, 900])
    mean, sigma, kept, dropped = robust_mean(x, 3.5)
    assert (kept, dropped) == (7, 1)
    assert mean == pytest.approx(np.mean(x[:-1]))
    # all equal codes: MAD 0, the 0.5-step floor keeps every reading
    assert robust_mean(np.full(8, 512.0), 3.5)[2] == 8


def test_homing_refuses_out_of_table_5_3_and_rail_naming_the_joint():
    cfg = default_config()
    desc = default_description()
    knee = Joint.LEFT_KNEE_PITCH
    outside_deg = math.degrees(desc.joint(knee).lower_rad) - 3.0  # 31 steps beyond

    def read_mv(j):
        if j is knee:
            return (512 + outside_deg / SEED_DEG_PER_STEP) * 5000 / 1024
        if j is Joint.WAIST_YAW:
            return 0.0  # broken wire: the ADC rail
        return 512 * 5000 / 1024

    clock = iter(np.arange(0, 100, 0.01))
    readings = read_potentiometers(read_mv, cfg, clock=lambda: next(clock))
    problems = check_readings(readings, cfg)
    assert len(problems) == 2
    assert any(p.startswith("joint 11 (left_knee_pitch): potentiometer angle") and
               "outside Table 5.3" in p for p in problems)
    assert any(p.startswith("joint 15 (waist_yaw): potentiometer at the ADC rail")
               for p in problems)


def test_watch_trips_layer_2_when_the_drift_leaves_the_band():
    """A drift of r deg/s: the sliding mean over N cycles lags by (N - 1) / 2 cycles, so the
    trip comes at the first cycle k with r (k - (N - 1) / 2) dt > band (+-1 cycle)."""
    from aaubot.platform.can.units import joint_units
    from aaubot.platform.watch import PotWatch
    from aaubot.robot.wiring import MOTORS_BY_INDEX

    cfg = default_config()
    watch = PotWatch(cfg, joint_units)
    dt, rate = 0.004, 20.0  # s, deg/s on joint 19
    j = Joint.LEFT_SHOULDER_PITCH
    theta = np.radians(-13.5)
    qc = np.array([joint_units(m.joint).position_qc(theta if m.joint is j else 0.0)
                   for m in MOTORS_BY_INDEX])
    band = cfg.watch.band_deg(SEED_DEG_PER_STEP, theta)
    n = cfg.watch.window_cycles
    trip_at = None
    for k in range(400):
        pot_deg = np.zeros(23)
        pot_deg[[m.index for m in MOTORS_BY_INDEX if m.joint is j]] = -13.5 + rate * k * dt
        mv = (512 + pot_deg / SEED_DEG_PER_STEP) * 5000 / 1024
        trip = watch.update(qc, np.round(mv))
        if trip is not None:
            trip_at = k
            break
    assert trip is not None and trip.layer == 2 and trip.joint is j
    expected = band / (rate * dt) + (n - 1) / 2
    assert abs(trip_at - expected) <= 2.0  # mV rounding (0.05 step) and the cycle grid
    assert "joint 19 (left_shoulder_pitch)" in trip.detail


def test_watch_layer_3_on_a_potentiometer_outside_table_5_3():
    from aaubot.platform.can.units import joint_units
    from aaubot.platform.watch import PotWatch

    cfg = default_config()
    watch = PotWatch(cfg, joint_units)
    upper = math.degrees(default_description().joint(Joint.WAIST_PITCH).upper_rad)
    deg = np.zeros(23)
    deg[14] = upper + 1.0  # motor 14 = waist pitch (Table K.1 order); encoder agrees
    qc = np.zeros(23)
    qc[14] = joint_units(Joint.WAIST_PITCH).position_qc(math.radians(upper + 1.0))
    mv = np.round((512 + deg / SEED_DEG_PER_STEP) * 5000 / 1024)
    trips = [watch.update(qc, mv) for _ in range(cfg.watch.window_cycles)]
    assert trips[-1] is not None and trips[-1].layer == 3
    assert "joint 17 (waist_pitch)" in trips[-1].detail


def test_fit_recovers_the_hidden_calibration_of_the_powerup_model():
    """Synthetic sweep (the emulator's own code model): zero and gain within 4 standard
    errors plus the rounding bias of a 1-step-noise signal (< 0.05 step, dithered)."""
    from aaubot.calibrate.pots import fit_potentiometer
    from aaubot.platform.servers.powerup import PowerUpModel

    model = PowerUpModel(seed=7, zero_offset_steps_rms=20, gain_error_rms=0.01,
                         noise_steps_rms=1.0)
    # seed 7: joint 8 +26.8 steps / gain -2.5 %, joint 17 -26.9 steps / -0.8 %
    for j in (Joint.LEFT_HIP_YAW, Joint.WAIST_PITCH):
        theta = np.radians(-10.0 if j is Joint.LEFT_HIP_YAW else 20.0) + \
            np.radians(5.0) * np.sin(np.linspace(0, 2 * np.pi, 400))
        codes = [model.code(j.index, t, 0.0) for t in theta]
        z, d, rms, se_z, se_d = fit_potentiometer(np.degrees(theta), codes)
        true = model.true_calibration(j)
        assert abs(z - true.zero_code) < 4 * se_z + 0.05
        assert abs(d - true.deg_per_step) < 4 * se_d
        assert rms == pytest.approx(math.sqrt(1 + 1 / 12), rel=0.15)  # noise + rounding
        assert abs(true.zero_code - 512) > 20 * se_z  # the offset was there to find
        assert abs(true.deg_per_step - SEED_DEG_PER_STEP) > 4 * se_d  # and the gain error


def test_emulated_epos_homing_method_35_sets_position_actual():
    """Firmware 9.3.12: the present position becomes Home position (0x2081); the demand
    moves with it, the motor does not (the backend still counts from its own zero)."""
    import canopen

    from aaubot.platform.can.epos_emulator import EposEmulator, SimpleMotorBackend

    class _Loop:  # canopen.Network needs a bus for the node's own frames only
        def send(self, msg, timeout=None):
            pass

    backend = SimpleMotorBackend(Joint.RIGHT_KNEE_PITCH, initial_angle_rad=0.2)
    emu = EposEmulator(4, backend)
    net = canopen.Network(_Loop())
    emu.attach(net)
    emu.advance_to(0.0)
    emu.advance_to(0.002)
    raw = emu.sample.position_qc
    sdo = emu.node.sdo
    sdo[0x6060].raw = 6
    sdo[0x6098].raw = 35
    sdo[0x2081].raw = 123456
    for cw in (0x06, 0x0F, 0x1F):
        sdo[0x6040].raw = cw
    assert sdo[0x6041].raw & (1 << 12) and sdo[0x6041].raw & (1 << 15)
    assert sdo[0x6064].raw == 123456
    assert emu.home_shift_qc == 123456 - raw
    sdo[0x6040].raw = 0x06
    sdo[0x6060].raw = -1
    emu.advance_to(0.010)
    assert abs(sdo[0x6064].raw - 123456) <= 2  # disabled, at rest: no jump


def test_probe_and_up_refuse_missing_devices_with_one_line(capsys):
    from aaubot.cli import main

    assert main(["platform", "up", "--can", "1=virtual:x", "--seconds", "1"]) == 2
    assert "five (Table K.1)" in capsys.readouterr().err
    assert main(["platform", "probe", "--json"]) == 2
    assert "no devices given" in capsys.readouterr().err
    assert ACTUATED  # the joints the probe reads


def test_attach_refuses_an_unhomed_platform_naming_why():
    """A walk starts only on a homed platform: the segment's homing record decides."""
    import os

    from aaubot.errors import DeviceError
    from aaubot.platform.robotio import attach_platform
    from aaubot.platform.shm.layout import HOMING_DTYPE, Segment

    name = f"hwtest-{os.getpid()}"
    seg = Segment.create(name, 0.004, replace=True)
    try:
        rec = np.zeros(1, HOMING_DTYPE)[0]
        rec["reason"] = b"homing refused: joint 11 (left_knee_pitch): potentiometer at the rail"
        seg.write("homing", rec)
        with pytest.raises(DeviceError, match="not homed.*joint 11"):
            attach_platform(name)
        rec["homed"] = 1
        seg.write("homing", rec)
        checked = attach_platform(name, attach=False)  # the checks pass; nothing attached
        assert checked.read("ring_head")["controller_pid"] == 0
        checked.close()
    finally:
        seg.close()


def test_watch_leaves_out_cycles_without_a_sample():
    """A cycle whose TxPDO did not arrive carries the driver's older values (the zeros before
    the first sample): it is not averaged.  With it, 1 zero-mV reading in 25 shifts the mean
    of the left knee at 36 deg by (36 + 50) / 25 = 3.4 deg, beyond its band (2.9 deg)."""
    from aaubot.platform.can.units import joint_units
    from aaubot.platform.watch import PotWatch
    from aaubot.robot.wiring import MOTORS_BY_INDEX

    cfg = default_config()
    j = Joint.LEFT_KNEE_PITCH
    theta = math.radians(36.0)
    qc = np.array([joint_units(m.joint).position_qc(theta if m.joint is j else 0.0)
                   for m in MOTORS_BY_INDEX])
    deg = np.array([36.0 if m.joint is j else 0.0 for m in MOTORS_BY_INDEX])
    mv = np.round((512 + deg / SEED_DEG_PER_STEP) * 5000 / 1024)
    first = [m.index for m in MOTORS_BY_INDEX if m.joint is j][0]
    missing = np.ones(23, dtype=bool)
    missing[first] = False
    n = cfg.watch.window_cycles
    for fresh_first in (False, True):
        watch = PotWatch(cfg, joint_units)
        trips = [watch.update(np.zeros(23), np.zeros(23), missing if fresh_first else None)]
        trips += [watch.update(qc, mv, np.ones(23, dtype=bool)) for _ in range(n - 1)]
        if fresh_first:  # the zero cycle left out: 24 cycles, no mean yet, then fine
            assert watch.count == n - 1 and trips == [None] * n
            assert watch.update(qc, mv) is None
        else:  # averaged in: the zeros trip the watch at the window's first mean
            assert trips[-1] is not None and trips[-1].layer in (2, 3)


def test_snapshot_carries_the_watch_trip_and_the_supervisor_trips_with_its_reason():
    """Layer 2 of issue 16 on the controller's side: the CAN server's safe state for the
    encoder-potentiometer watch reaches the snapshot (``cycle.fault``), and the supervisor
    of the walk trips with the reason ``encoder-potentiometer disagreement`` (all off); the
    same safe state for another reason does not give this reason."""
    import os

    from aaubot.control.supervisor import SafeState, Supervisor, TripReason
    from aaubot.platform.robotio import snapshot_from_records
    from aaubot.platform.shm.layout import SAFE_STATE_REASONS, Segment
    from aaubot.robot.wiring import MOTORS_BY_INDEX
    from aaubot.robotio.interface import AmplifierMode

    seg = Segment.create(f"supreason-{os.getpid()}", 0.004, replace=True)
    try:
        flags = seg.read("flags")
        flags["enable"][:] = 1
        seg.write("flags", flags)
        epos = seg.read("epos")
        epos["motor"]["sequence"] = 1
        epos["motor"]["fresh"] = 1
        knee = [m.index for m in MOTORS_BY_INDEX if m.joint is Joint.LEFT_KNEE_PITCH][0]
        epos["motor"]["position_rad"][knee] = math.radians(36.0)
        epos["motor"]["absolute_rad"][knee] = math.radians(29.0)
        seg.write("epos", epos)
        results = {}
        for reason in ("encoder_potentiometer", "device_silent"):
            cycle = seg.read("cycle")
            cycle["cycle"], cycle["safe_state"] = 7, 1
            cycle["fault"] = SAFE_STATE_REASONS.index(reason)
            seg.write("cycle", cycle)
            snap = snapshot_from_records(seg.read("flags"), seg.read("cycle"), seg.read("epos"),
                                         seg.read("fts"), seg.read("imu"))
            sup = Supervisor()
            z = np.zeros(23)
            cmd = sup.filter(snap, np.full(23, int(AmplifierMode.CURRENT)), z, z, z)
            results[reason] = (snap.valid["encoder_potentiometer"], sup.trip, cmd)
    finally:
        seg.close()
    valid, trip, cmd = results["encoder_potentiometer"]
    assert valid is False
    assert trip is not None and trip.reason is TripReason.ENCODER_POTENTIOMETER
    assert trip.action is SafeState.DISABLE and trip.tick == 1
    assert trip.to_json()["reason"] == "encoder-potentiometer disagreement"
    assert "joint 11 (left_knee_pitch) potentiometer 29.00 deg, encoder 36.00 deg" in \
        trip.detail
    assert (np.asarray(cmd.mode) == int(AmplifierMode.DISABLED)).all()
    valid, trip, _ = results["device_silent"]
    assert valid is True and (trip is None or trip.reason is not
                              TripReason.ENCODER_POTENTIOMETER)
