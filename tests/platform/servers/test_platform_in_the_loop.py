"""The whole emulated platform in the loop against the same run in process.

Commands go out as CAN frames to the emulated EPOS amplifiers, the virtual robot behind
them steps in lockstep, the readings come back through TxPDOs (encoders, velocity,
current, potentiometers) and through ptys (FTS via Lorenz SOSM, IMU via Xsens MTData2)
into the shared memory and out of ShmRobotIO.  Everything runs in lockstep, so the
comparison is exact up to the wire formats' quantisation, for both CAN transports.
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
def reference():
    ref_robot = VirtualRobot(SimConfig(control_period_s=0.004, seed=0))
    return _run(ref_robot, CYCLES), ref_robot.ground_truth()


@pytest.fixture(scope="module")
def runs(reference):
    """The same run through the platform: the stand-in robot (its own process, the loopback
    CAN hub over 127.0.0.1 TCP, ptys) and the platform on its device file."""
    ref, ref_final = reference
    io, handle = open_platform(True, PlatformConfig(seed=0))
    try:
        # modes are per motor (P1), but J.2 carries position mode here: profile position
        # (0x607A) is not mapped, and the write names the motor
        with pytest.raises(ConfigError, match="right_hip_roll_1: mode PROFILE_POSITION is "
                                              "not mapped"):
            bad = position_command(np.zeros(19), AmplifierMode.POSITION)
            io.write(CommandSet(np.where(np.arange(23) == 3,
                                         int(AmplifierMode.PROFILE_POSITION), bad.mode),
                                bad.position_rad, bad.velocity_rad_s, bad.current_a))
        amps = []
        plat = _run(io, CYCLES, lambda k: amps.append(handle.segment.read("fts").copy()))
        # the stand-in's ground truth (its view): the step count says when it is there
        deadline = time.monotonic() + 2.0
        while int((emulation := handle.emulation())["steps"]) < CYCLES and \
                time.monotonic() < deadline:
            time.sleep(0.005)
        status = handle.status()
        # the controller's close() disables the amplifiers without a fault (M9)
        io.close()
        deadline = time.monotonic() + 5.0
        while handle.emulation()["drive_enabled"].any() and time.monotonic() < deadline:
            time.sleep(0.01)
        after_close = {"emulation": handle.emulation(),
                       "cycle": handle.segment.read("cycle").copy(),
                       "status": handle.status()}
    finally:
        io.close()
        report = handle.close()
    return ref, ref_final, plat, emulation, status, report, amps, after_close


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


def test_fts_path_is_lockstep(runs):
    """The FTS emulators write the frames of each period on the model clock and the SYNC
    waits until the RS485 server has published them (M5): at cycle k every amplifier's
    newest frame carries cycle k's in-process bridge counts, and each foot's wrench is the
    in-process wrench to the amplifiers' 16-bit quantisation."""
    from aaubot.platform.calibration import ThreeBeamSensor
    from aaubot.platform.serial.fts_layout import AMPLIFIERS, Foot, channel_indices
    from aaubot.platform.serial.lorenz_emulator import LOCKSTEP_PREROLL_FRAMES

    ref, _, plat, emulation, *_ = runs
    amps = runs[6]
    assert int(emulation["serial_late"]) == 0  # every cycle's frames were in time
    calibration = ThreeBeamSensor().calibration()  # what emulation and server both use
    counts_ref = {side: calibration.counts_from_wrench(
        np.array([getattr(s, f"fts_{side}").as_array() for s in ref])) for side in
        ("right", "left")}
    for k in range(CYCLES):
        for j, spec in enumerate(AMPLIFIERS):
            side = "right" if spec.foot is Foot.RIGHT else "left"
            ia, ib = channel_indices(spec.beam)
            got = np.array([amps[k]["amplifier"][j]["shear_counts"],
                            amps[k]["amplifier"][j]["bending_counts"]], dtype=float)
            want = counts_ref[side][k, [ia, ib]]
            # the frame is cycle k's bridge signals rounded to 16-bit counts: within 0.5
            # count (+ float slack of the mV/V round trip); any other cycle's differs by
            # far more while the robot settles
            assert np.max(np.abs(got - want)) <= 0.5 + 1e-6, (spec.sw_id, k, got, want)
            # 1250 S/s and 4 ms: 5 frames per period after the pre-roll at t = 0;
            # counter = frames - 1 (mod 256)
            frames = LOCKSTEP_PREROLL_FRAMES + 5 * k
            assert int(amps[k]["amplifier"][j]["counter"]) == (frames - 1) & 0xFF
    # wrench = C counts + c0 (eq. 3.4): the rounding of each count (<= 0.5) reaches
    # component i as at most 0.5 * sum_j |C_ij|
    bound = 0.5 * np.abs(calibration.matrix).sum(axis=1) + 1e-6
    for side in ("right", "left"):
        w_ref = np.array([getattr(s, f"fts_{side}").as_array() for s in ref])
        w_plat = np.array([getattr(s, f"fts_{side}").as_array() for s in plat])
        err = np.abs(w_plat - w_ref)
        assert np.all(err <= bound), (side, err.max(axis=0), bound)
        # and not trivially: the quantisation is visible but small against the load
        assert 0 < err[:, 2].max() < 1e-3 * np.abs(w_ref[:, 2]).max()
    assert all(s.valid["fts"] for s in plat)


def _imu_source_cycle(k: int) -> int:
    """0-based in-process cycle whose reading the platform IMU shows at 0-based cycle k:
    the newest 200 Hz packet at t_k = 4k ms is n = floor(4k / 5), sampled at 5n ms, and
    carries the newest 250 Hz reading at or before that time, cycle floor(5n / 4)."""
    n = (4 * k) // 5
    return (5 * n) // 4


def test_imu_path_is_lockstep(runs):
    """The IMU emulator writes its 200 Hz packets by model time (0.8 per 4 ms period):
    the platform's IMU at cycle k is the in-process reading of the cycle that packet was
    sampled in, to float32 (Xsens MTData2)."""
    ref, _, plat, *_ = runs
    lags = set()
    for k in range(CYCLES):
        j = _imu_source_cycle(k)
        lags.add(k - j)
        for field in ("orientation_wxyz", "rate_of_turn_rad_s", "acceleration_m_s2"):
            got = getattr(plat[k].imu, field)
            want = getattr(ref[j].imu, field)
            # float32 on the wire: half an ulp of each value (2^-24 relative) + 1e-12
            np.testing.assert_allclose(got, want, rtol=2.0 ** -23, atol=1e-12,
                                       err_msg=f"{field} at cycle {k}")
    assert lags == {0, 1}  # a 200 Hz packet is < 5 ms old: the reading of this or the last cycle
    assert all(s.valid["imu"] for s in plat)


def test_close_disables_without_fault(runs):
    """ShmRobotIO.close() commands every amplifier DISABLED: the driver's non-terminal
    disable_all, not the safe state (M9)."""
    after = runs[7]
    assert not after["emulation"]["drive_enabled"].any()
    assert after["emulation"]["node_present"].all()
    assert not bool(after["cycle"]["safe_state"])
    assert after["status"]["servers"]["can"]["state"] == "running"


def test_shutdown_leaves_amplifiers_disabled(runs):
    status, report = runs[4], runs[5]
    assert status["servers"]["can"]["state"] == "running"
    assert {d["health"] for d in status["devices"]["epos"]} == {"ok"}
    assert report["amplifiers_enabled_at_exit"] == []
    assert all(code == 0 for code in report["exit_codes"].values()), report["exit_codes"]
