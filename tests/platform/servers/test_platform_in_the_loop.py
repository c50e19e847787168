"""The whole emulated platform in the loop against the same run in process.

Commands go out as CAN frames to the emulated EPOS amplifiers, the virtual robot behind
them steps in lockstep, the readings come back through TxPDOs (encoders, velocity,
current, potentiometers) and through ptys (FTS via Lorenz SOSM, IMU via Xsens MTData2)
into the shared memory and out of ShmRobotIO.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from aaubot.errors import ConfigError
from aaubot.platform.can.units import POT_RAD_PER_STEP
from aaubot.platform.robotio import PlatformConfig, open_platform
from aaubot.robot.joints import Joint
from aaubot.robotio.interface import AmplifierMode, CommandSet
from aaubot.sim.robot import SimConfig, VirtualRobot, position_command

CYCLES = 150  # 0.6 s at the seed's 250 Hz


def _target(k: int) -> np.ndarray:
    """A position hold with three joints ramped over 0.3 s, inside Table 5.3's limits."""
    s = min(1.0, k / 75)
    q = np.zeros(19)
    q[Joint.LEFT_SHOULDER_PITCH.index] = math.radians(5.0) * s
    q[Joint.RIGHT_SHOULDER_PITCH.index] = math.radians(-10.0) * s
    q[Joint.WAIST_YAW.index] = math.radians(5.0) * s
    return q


def _run(io, cycles: int, extra=None):
    snaps = []
    for k in range(cycles):
        snap = io.read()
        snaps.append(snap)
        if extra is not None:
            extra(k)
        io.write(position_command(_target(k), AmplifierMode.POSITION))
        io.step()
    return snaps


@pytest.fixture(scope="module")
def runs():
    ref_robot = VirtualRobot(SimConfig(control_period_s=0.004, seed=0))
    ref = _run(ref_robot, CYCLES)
    ref_final = ref_robot.ground_truth()
    io, handle = open_platform(True, PlatformConfig(seed=0))
    try:
        with pytest.raises(ConfigError, match="all motors must share it"):
            bad = position_command(np.zeros(19), AmplifierMode.POSITION)
            io.write(CommandSet(np.where(np.arange(23) == 3, int(AmplifierMode.CURRENT),
                                         bad.mode), bad.position_rad, bad.velocity_rad_s,
                                bad.current_a))
        amps = []
        plat = _run(io, CYCLES, lambda k: amps.append(handle.segment.read("fts").copy()))
        # the emulation publishes its ground truth just after the SYNC it answered: give
        # it the moment it needs (the step count says when it is there)
        deadline = time.monotonic() + 2.0
        while int(handle.segment.read("emulation")["steps"]) < CYCLES and \
                time.monotonic() < deadline:
            time.sleep(0.005)
        emulation = handle.segment.read("emulation").copy()
        status = handle.status()
    finally:
        io.close()
        report = handle.close()
    return ref, ref_final, plat, emulation, status, report, amps


def test_timing_matches(runs):
    ref, _, plat, emulation, *_ = runs
    # cycle k of the platform is the state after k - 1 steps, as VirtualRobot.read()
    assert [s.sequence for s in plat] == list(range(1, CYCLES + 1))
    np.testing.assert_allclose([s.time_s for s in plat], [s.time_s for s in ref], atol=1e-9)
    assert int(emulation["steps"]) == CYCLES  # the emulation stepped once per command


def test_can_path_is_exact(runs):
    """Encoders, velocity and current cross the CAN path in EPOS integer units that the
    virtual robot's own readings already are (qc, whole rpm, mA): equal to rounding."""
    ref, ref_final, plat, emulation, *_ = runs
    q_ref = np.array([s.joint_position_rad for s in ref])
    q_plat = np.array([s.joint_position_rad for s in plat])
    moved = np.nanmax(np.abs(q_ref[-1] - q_ref[0]))
    assert moved > math.radians(9.0)  # the run is not trivially still
    # 1e-9 rad: float round trip qc -> rad -> qc; any lost or late command is >= 1 qc
    # (~1e-5 rad at these gears) and any cycle slip far more
    np.testing.assert_allclose(q_plat, q_ref, atol=1e-9, equal_nan=True)
    v_ref = np.array([s.joint_velocity_rad_s for s in ref])
    v_plat = np.array([s.joint_velocity_rad_s for s in plat])
    np.testing.assert_allclose(v_plat, v_ref, atol=1e-9, equal_nan=True)
    i_ref = np.array([s.motor_current_a for s in ref])
    i_plat = np.array([s.motor_current_a for s in plat])
    np.testing.assert_allclose(i_plat, i_ref, atol=1e-9)
    # ground truth of the emulated robot after the last step = the in-process robot's
    np.testing.assert_allclose(emulation["joint_position_rad"], ref_final.joint_position_rad,
                               atol=1e-12)
    np.testing.assert_allclose(emulation["base_position_m"], ref_final.base_position_m,
                               atol=1e-12)


def test_potentiometer_within_one_adc_step(runs):
    ref, _, plat, *_ = runs
    a_ref = np.array([s.joint_absolute_rad for s in ref])
    a_plat = np.array([s.joint_absolute_rad for s in plat])
    # the EPOS path re-quantises the virtual robot's potentiometer reading on the
    # driver's 10-bit scale (100 deg / 1024, units.py): half a step of each scale
    sim_step = np.nanmax(np.abs(np.diff(a_ref, axis=0)[np.diff(a_ref, axis=0) != 0]))
    tol = 0.5 * POT_RAD_PER_STEP + 0.5 * max(sim_step, POT_RAD_PER_STEP) + 1e-9
    assert np.nanmax(np.abs(a_plat - a_ref)) <= tol


def _best_lag(values_plat: np.ndarray, values_ref: np.ndarray, max_lag: int):
    """Per cycle k, the lag L in 0..max_lag for which the platform's value at k is closest
    to the in-process value at k - L, and that distance (max-abs over the vector)."""
    lags, dist = [], []
    for k in range(len(values_plat)):
        cands = [(np.max(np.abs(values_plat[k] - values_ref[k - lag])), lag)
                 for lag in range(0, min(max_lag, k) + 1)]
        d, lag = min(cands)
        lags.append(lag)
        dist.append(d)
    return np.array(lags), np.array(dist)


def test_serial_path_carries_snapshot_values(runs):
    """The FTS and IMU paths are asynchronous (own wall-clock threads, M5): every reading
    must be one of the virtual robot's readings of an earlier cycle, to quantisation."""
    ref, _, plat, *_ = runs
    from aaubot.platform.calibration import ThreeBeamSensor
    from aaubot.platform.serial.fts_layout import AMPLIFIERS, Foot, channel_indices

    amps = runs[-1]
    first = 25  # the serial drivers' first frames may predate the first cycles
    # the pty path lags by wall time, not by cycles, and is not lockstep (M5): a reading
    # may be any earlier cycle's; what must hold is that it *is* one cycle's, to the count
    calibration = ThreeBeamSensor().calibration()  # what emulation and server both use
    counts_ref = {side: calibration.counts_from_wrench(
        np.array([getattr(s, f"fts_{side}").as_array() for s in ref])) for side in
        ("right", "left")}
    for k in range(first, CYCLES):
        for j, spec in enumerate(AMPLIFIERS):
            side = "right" if spec.foot is Foot.RIGHT else "left"
            ia, ib = channel_indices(spec.beam)
            got = np.array([amps[k]["amplifier"][j]["shear_counts"],
                            amps[k]["amplifier"][j]["bending_counts"]], dtype=float)
            want = counts_ref[side][:k + 1][:, [ia, ib]]
            # each amplifier frame is one snapshot's bridge signals rounded to 16-bit
            # counts: within 0.5 count (+ float slack) of one of the recent cycles
            err = np.min(np.max(np.abs(want - got), axis=1))
            assert err <= 0.5 + 1e-6, (spec.sw_id, k, err)
    # the feet together carry the robot's weight as in process (mean of the last 40
    # cycles; 2 %: frames of mixed ages within a foot, seed 4.7.1's accepted jitter)
    fz_ref = np.mean([s.fts_right.force_n[2] + s.fts_left.force_n[2] for s in ref[-40:]])
    fz_plat = np.mean([s.fts_right.force_n[2] + s.fts_left.force_n[2] for s in plat[-40:]])
    assert fz_plat == pytest.approx(fz_ref, rel=0.02)
    q_ref = np.array([s.imu.orientation_wxyz for s in ref])
    q_plat = np.array([s.imu.orientation_wxyz for s in plat])
    _, dist = _best_lag(q_plat, q_ref, CYCLES)
    assert np.max(dist[first:]) < 1e-6  # float32 on the wire (Xsens MTData2)


def test_shutdown_leaves_amplifiers_disabled(runs):
    *_, status, report, _ = runs
    assert status["servers"]["can"]["state"] == "running"
    assert {d["health"] for d in status["devices"]["epos"]} == {"ok"}
    assert report["amplifiers_enabled_at_exit"] == []
    assert all(code == 0 for code in report["exit_codes"].values()), report["exit_codes"]
