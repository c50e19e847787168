"""EPOS emulator and driver: SDO configuration, state machine, cycle, faults -> safe state."""

from __future__ import annotations

import struct

import can
import canopen
import numpy as np
import pytest

from aaubot.errors import DeviceError
from aaubot.platform.can.epos_driver import DriverConfig, EposDriver, FaultReason
from aaubot.platform.can.epos_emulator import (
    AmplifierDemand,
    EmulatedBusNodes,
    EposEmulator,
    SimpleMotorBackend,
)
from aaubot.platform.can.od import DriveState, EmcyCode, Obj, load_object_dictionary
from aaubot.platform.can.plan import PdoPlan
from aaubot.platform.can.selftest import EmulatedCanPlatform, run_throughput_test
from aaubot.platform.can.simbus import SimCanEndpoint
from aaubot.platform.can.units import joint_units
from aaubot.robot.joints import Joint
from aaubot.robot.wiring import MOTORS_BY_INDEX
from aaubot.robotio.interface import AmplifierMode

BUS1 = [m for m in MOTORS_BY_INDEX if m.can_bus == 1]  # waist: nodes 0x0F, 0x10, 0x11


@pytest.fixture
def virtual_bus1(request):
    """Bus 1's three emulated amplifiers and a driver on a python-can virtual bus."""
    channel = f"epos-{request.node.name}"
    emu_bus = can.Bus(interface="virtual", channel=channel)
    drv_bus = can.Bus(interface="virtual", channel=channel)
    emus = [EposEmulator(m.node_id, SimpleMotorBackend(m.joint)) for m in BUS1]
    group = EmulatedBusNodes(emu_bus, emus)
    yield drv_bus, emus, group
    group.close()
    emu_bus.shutdown()
    drv_bus.shutdown()


def test_driver_configures_by_sdo_on_virtual_bus(virtual_bus1):
    drv_bus, emus, _ = virtual_bus1
    plan = PdoPlan.preset("all", AmplifierMode.POSITION)
    # 20 Hz: this test is about the SDO configuration; at 250 Hz a read window is 4 ms, which
    # the virtual bus's notifier threads missed once on a loaded CI host (the TxPDOs came
    # after the window and were rightly dropped).  The real-rate cycle is the self-test's.
    drv = EposDriver({1: drv_bus}, DriverConfig(plan=plan, max_following_error_qc=1234,
                                                 rate_hz=20.0))
    drv.configure()
    for e, m in zip(emus, BUS1, strict=True):
        assert e.nmt_state == "PRE-OPERATIONAL"
        assert e.mode is AmplifierMode.POSITION
        assert e._stored(int(Obj.MAX_FOLLOWING_ERROR)) == 1234
        assert (e.gains.kp, e.gains.ki, e.gains.kd) == (100, 10, 200)  # seed Table 7.1
        assert (e.velocity_gains.kp_ma_per_rad_s, e.velocity_gains.ki_ma_per_rad) == (20, 500)
        # RxPDO 1, 2, 3 listen to the joint's J.1, J.2, J.3 frames and end with the mode's
        # setting value (0x206B, 0x2062: 32 bit; 0x2030: 16 bit); RxPDO 4 = control word +
        # this amplifier's mode byte 0x6060 (P1)
        for number, family, obj, bits in ((1, AmplifierMode.VELOCITY, 0x206B, 32),
                                           (2, AmplifierMode.POSITION, 0x2062, 32),
                                           (3, AmplifierMode.CURRENT, 0x2030, 16)):
            frame = plan.command_frame_of(m.joint, family)
            assert e._stored(0x1400 + number - 1, 1) & 0x7FF == frame.cob_id
            n = e._stored(0x1600 + number - 1, 0)
            assert e._stored(0x1600 + number - 1, n) == (obj << 16) | bits
            skipped = sum(e._stored(0x1600 + number - 1, k) & 0xFF for k in range(1, n)) // 8
            assert skipped == frame.offset_of(m.joint)  # fillers = the bytes before (C3)
        assert e._stored(0x1403, 1) & 0x7FF == 0x501
        n = e._stored(0x1603, 0)
        assert e._stored(0x1603, 1) == (0x6040 << 16) | 16
        assert e._stored(0x1603, n) == (0x6060 << 16) | 8
        mapped = sum(e._stored(0x1603, k) & 0xFF for k in range(1, n + 1)) // 8
        assert mapped == PdoPlan.mode_byte_offset(m) + 1
        # TxPDO1/2 enabled, synchronous every SYNC; TxPDO3 disabled (plan "all")
        assert e._stored(0x1800, 2) == 1 and not e._stored(0x1800, 1) & (1 << 31)
        assert e._stored(0x1802, 1) & (1 << 31)
        u = joint_units(m.joint)
        assert e._stored(0x607D, 2) == max(u.position_qc(-0.0), u.position_qc(
            np.radians(56 if m.joint == Joint.WAIST_PITCH else
                       {Joint.WAIST_YAW: 28, Joint.WAIST_ROLL: 11}[m.joint])))
    drv.start()
    assert all(e.state == DriveState.OPERATION_ENABLED for e in emus)
    for _ in range(5):
        drv.begin_cycle()
        assert drv.wait_samples(1.0)  # generous: virtual bus threads on a loaded machine
        record = drv.end_cycle()
        drv.send_commands()
    assert record.fresh[[m.index for m in BUS1]].all()
    drv.close()


def test_state_machine_by_sdo(virtual_bus1):
    drv_bus, emus, _ = virtual_bus1
    net = canopen.Network(drv_bus)
    net.notifier = can.Notifier(drv_bus, net.listeners, 0.1)
    node = net.add_node(canopen.RemoteNode(0x0F, load_object_dictionary(0x0F)))
    e = emus[0]
    sdo = node.sdo
    assert DriveState.from_statusword(sdo[Obj.STATUSWORD].raw) == DriveState.SWITCH_ON_DISABLED
    sdo[Obj.CONTROLWORD].raw = 0x0006  # shutdown
    assert e.state == DriveState.READY_TO_SWITCH_ON
    sdo[Obj.CONTROLWORD].raw = 0x0007  # switch on
    assert e.state == DriveState.SWITCHED_ON
    sdo[Obj.CONTROLWORD].raw = 0x000F  # enable operation
    assert (sdo[Obj.STATUSWORD].raw & 0x6F) == 0x27  # PROTOCOLS.md "operation enabled"
    sdo[Obj.CONTROLWORD].raw = 0x0002  # quick stop
    assert e.state == DriveState.QUICK_STOP_ACTIVE
    sdo[Obj.CONTROLWORD].raw = 0x0000  # disable voltage
    assert e.state == DriveState.SWITCH_ON_DISABLED
    sdo[Obj.MODES_OF_OPERATION].raw = -3
    assert sdo[Obj.MODES_OF_OPERATION_DISPLAY].raw == -3
    with pytest.raises(canopen.SdoAbortedError):
        sdo[Obj.MODES_OF_OPERATION].raw = 7  # interpolated position: not emulated
    e.fault(EmcyCode.GENERIC)
    assert e.state == DriveState.FAULT
    sdo[Obj.CONTROLWORD].raw = 0x0080  # fault reset (rising edge of bit 7)
    assert e.state == DriveState.SWITCH_ON_DISABLED
    net.notifier.stop(1.0)


def test_backend_position_loop_tracks_a_step():
    # Seed Table 7.1 gains on the arm motor: a 200 qc step settles without overshooting
    # the 2000 qc following-error window, and ends within 2 qc (integral action).
    b = SimpleMotorBackend(Joint.LEFT_SHOULDER_PITCH)
    d = AmplifierDemand(True, AmplifierMode.POSITION, position_qc=200.0, current_limit_ma=5000)
    peak = 0
    for _ in range(500):
        s = b.step(d)
        peak = max(peak, s.position_qc)
    assert abs(s.position_qc - 200) <= 2
    assert peak < 200 + 2000


def _platform(plan_name: str, rate: float, buses=(2,), **cfg):
    plan = PdoPlan.preset(plan_name)
    config = DriverConfig(plan=plan, rate_hz=rate, **cfg) if cfg else None
    p = EmulatedCanPlatform(plan, rate, realtime=False, buses=buses, driver_config=config)
    p.bring_up()
    return p


def test_seed_plan_has_no_loss_at_250_hz_and_overfull_plan_loses():
    # Bus 2 (5 amplifiers, the left arm): seed plan = 2425 worst-case bits per cycle.
    p = _platform("seed", 250.0)
    try:
        ok = run_throughput_test(p, 60)
    finally:
        p.close()
    assert ok.lost_samples == 0 and ok.left_arm_repeated == 0
    p = _platform("seed", 500.0)  # 2 ms cycle < the ~2.1 ms the frames need
    try:
        bad = run_throughput_test(p, 60)
    finally:
        p.close()
    assert bad.lost_samples_fraction > 0.1
    p = _platform("all", 500.0)  # the plan the budget admits at 500 Hz
    try:
        fine = run_throughput_test(p, 60)
    finally:
        p.close()
    assert fine.lost_samples == 0


def test_following_error_trips_into_safe_state():
    p = _platform("all", 250.0, max_following_error_qc=20)
    try:
        drv = p.driver
        arm = Joint.LEFT_SHOULDER_PITCH

        def jump(t: float) -> np.ndarray:
            q = np.zeros(19)
            q[arm.index] = -0.2  # 0.2 rad at the joint = 28,000 qc at the motor
            return q

        run_throughput_test(p, 20, command=jump)
    finally:
        p.close()
    assert drv.safe
    f = drv.faults[0]
    assert f.reason is FaultReason.FOLLOWING_ERROR and f.code == 0x8611
    assert f.node_id == 0x13  # left arm, Table K.1
    assert not any(e.enabled for e in p.emulators.values())


def test_pdo_length_error_from_short_rxpdo():
    p = _platform("all", 250.0)
    try:
        intruder = SimCanEndpoint(p.system.buses[2], "intruder", queue_messages=False)
        intruder.send(can.Message(arbitration_id=0x306, data=b"\x00\x00", is_extended_id=False))
        run_throughput_test(p, 3)
        intruder.shutdown()
    finally:
        p.close()
    assert p.driver.safe
    assert p.driver.faults[0].code == EmcyCode.CAN_PDO_LENGTH
    assert not any(e.enabled for e in p.emulators.values())


def test_unplugged_amplifier_trips_watchdog():
    p = _platform("all", 250.0)
    try:
        run_throughput_test(p, 5)
        p.unplug(0x1D)  # left hip roll (2)
        result = run_throughput_test(p, 20)
    finally:
        p.close()
    drv = p.driver
    assert drv.safe and drv.faults[0].reason is FaultReason.DEVICE_SILENT
    assert drv.faults[0].node_id == 0x1D
    assert result.cycles == drv.config.watchdog_cycles  # stopped when the watchdog fired
    assert not any(e.enabled for n, e in p.emulators.items() if n != 0x1D)


def test_bus_off_goes_to_safe_state_and_other_buses_disable():
    p = _platform("all", 250.0, buses=(1, 2))
    try:
        run_throughput_test(p, 3)
        p.host_endpoints[1].bus_off = True
        run_throughput_test(p, 3)
    finally:
        p.close()
    drv = p.driver
    assert drv.safe and drv.faults[0].reason is FaultReason.BUS_OFF and drv.faults[0].bus == 1
    bus2 = [e for n, e in p.emulators.items() if any(
        m.node_id == n and m.can_bus == 2 for m in MOTORS_BY_INDEX)]
    assert bus2 and not any(e.enabled for e in bus2)


def test_sdo_timeout_when_an_amplifier_is_missing():
    plan = PdoPlan.preset("all")
    p = EmulatedCanPlatform(plan, 250.0, realtime=False, buses=(1,),
                            driver_config=DriverConfig(plan=plan, sdo_timeout_s=0.05))
    p.groups[1].unplug(0x10)  # waist roll never answers
    try:
        with pytest.raises(DeviceError, match="0x10"):
            p.bring_up()
    finally:
        p.close()
    assert p.driver.safe and p.driver.faults[0].reason is FaultReason.SDO_TIMEOUT


def test_unknown_cob_ids_are_reported_not_fatal():
    p = _platform("all", 250.0)
    try:
        stranger = SimCanEndpoint(p.system.buses[2], "stranger", queue_messages=False)
        stranger.send(can.Message(arbitration_id=0x7E5, data=b"\x01", is_extended_id=False))
        result = run_throughput_test(p, 5)
        stranger.shutdown()
    finally:
        p.close()
    assert p.driver.unknown_cob_ids == {0x7E5: 1}
    assert not p.driver.safe and result.lost_samples == 0


def test_current_mode_sends_mean_current_of_dual_joint():
    plan = PdoPlan.preset("all", AmplifierMode.CURRENT)
    p = EmulatedCanPlatform(plan, 250.0, realtime=False, buses=(4,), trace=True)
    p.bring_up()
    try:
        currents = np.zeros(23)
        knee = [m for m in MOTORS_BY_INDEX if m.joint == Joint.LEFT_KNEE_PITCH]
        currents[knee[0].index], currents[knee[1].index] = 0.2, 0.4
        p.driver.set_motor_currents(currents)
        p.driver.begin_cycle()
        p.scheduler.run_until(p.scheduler.now + 0.002)
        p.driver.end_cycle()
        p.driver.send_commands()
        p.scheduler.run_until(p.scheduler.now + 0.002)
    finally:
        p.close()
    frames = [r for r in p.system.buses[4].trace if r.arbitration_id == 0x404]
    assert frames, "no current frame 0x404 on bus 4"
    knee_ma = struct.unpack("<hhh", frames[-1].data)[0]
    assert knee_ma == 300  # mean of 0.2 A and 0.4 A (Table J.3: one current per joint)
    assert all(p.emulators[m.node_id]._current_setting_ma == 300 for m in knee)


def _cycle(p) -> None:
    p.driver.begin_cycle()
    p.scheduler.run_until(p.scheduler.now + 0.002)
    p.driver.end_cycle()
    p.driver.send_commands()
    p.scheduler.run_until(p.scheduler.now + 0.002)


def test_mixed_modes_and_a_mode_switch_never_run_a_stale_setpoint():
    # bus 4: left knee (dual), left ankle pitch (dual), left ankle roll
    bus4 = [m for m in MOTORS_BY_INDEX if m.can_bus == 4]
    modes = [AmplifierMode.CURRENT if m.unit == 2 else AmplifierMode.VELOCITY
             for m in MOTORS_BY_INDEX]  # strategy B's default shape (K3)
    plan = PdoPlan.preset("all", tuple(modes))
    p = EmulatedCanPlatform(plan, 250.0, realtime=False, buses=(4,), trace=True)
    p.bring_up()
    z = np.zeros(23)
    try:
        emus = {m.index: p.emulators[m.node_id] for m in bus4}
        assert all(e.mode is AmplifierMode.POSITION for e in emus.values())  # holding
        vel, cur = z.copy(), z.copy()
        for m in bus4:
            vel[m.index] = 0.01 * (1 + m.index % 3)  # rad/s, joint side
            cur[m.index] = 0.123 if m.unit == 2 else 0.0
        p.driver.set_command(tuple(modes), z, vel, cur)
        _cycle(p)
        for m in bus4:
            e = emus[m.index]
            u = joint_units(m.joint)
            if m.unit == 2:  # the slave: current mode, the slot of its joint in 0x404
                assert e.mode is AmplifierMode.CURRENT
                assert e._current_setting_ma == u.current_ma(0.123)
            else:
                assert e.mode is AmplifierMode.VELOCITY
                assert e._velocity_setting_rpm == u.velocity_rpm(vel[m.index])
        sent = [r.arbitration_id for r in p.system.buses[4].trace]
        assert 0x207 in sent and 0x208 in sent and 0x404 in sent and 0x307 not in sent
        # the supervisor's hold: every motor to POSITION on the measured angle, one cycle
        n_before = len(p.system.buses[4].trace)
        hold = np.array([joint_units(m.joint).position_rad(int(p.driver.position_qc[m.index]))
                         for m in MOTORS_BY_INDEX]) + 1e-4  # a target off the last demand
        p.driver.set_command(AmplifierMode.POSITION, hold, z, z)
        _cycle(p)
        frames = [r for r in p.system.buses[4].trace[n_before:]
                  if r.arbitration_id in (0x307, 0x308, 0x501)]
        # J.2 set-points before the control frame whose mode bytes switch the amplifiers
        assert [r.arbitration_id for r in frames] == [0x307, 0x308, 0x501]
        assert list(frames[-1].data[2:]) == [0xFF] * 5  # -1 = position mode, each node
        for m in bus4:
            e = emus[m.index]
            assert e.mode is AmplifierMode.POSITION
            assert e._position_setting_qc == joint_units(m.joint).position_qc(hold[m.index])
        assert p.driver.mode_switches == 2  # hold -> mixed -> position
        assert not p.driver.safe and not any(e._fault_code for e in emus.values())
    finally:
        p.close()


def test_close_leaves_every_amplifier_disabled():
    """An orderly close (control word 0 on every bus, simulated bus time): every emulated
    amplifier ends with its power stage off."""
    p = _platform("all", 250.0, buses=(2, 3))
    try:
        run_throughput_test(p, 10)
        assert all(e.enabled for e in p.emulators.values())  # the test is not trivial
    finally:
        p.close()
    assert not any(e.enabled for e in p.emulators.values())
