"""Amplifiers that protect themselves (issue 13): heartbeat consumer, NMT stop, quick stop,
emergency stop of every amplifier within one cycle."""

from __future__ import annotations

import time

import can
import numpy as np
import pytest

from aaubot.platform.can.epos_driver import (
    HEARTBEAT_CONSUMER_MS,
    DriverConfig,
    EposDriver,
    FaultReason,
)
from aaubot.platform.can.epos_emulator import (
    EmulatedBusNodes,
    EposEmulator,
    SimpleMotorBackend,
)
from aaubot.platform.can.od import MASTER_NODE_ID, DriveState, EmcyCode, Obj
from aaubot.platform.can.plan import PdoPlan
from aaubot.platform.can.selftest import EmulatedCanPlatform, run_throughput_test
from aaubot.robot.wiring import MOTORS_BY_INDEX
from aaubot.robotio.interface import AmplifierMode

BUS1 = [m for m in MOTORS_BY_INDEX if m.can_bus == 1]  # waist: nodes 0x0F, 0x10, 0x11


@pytest.fixture
def bus1(request):
    """Bus 1's three emulated amplifiers and a driver on a python-can virtual bus (real
    time: the consumers run on their own timer thread)."""
    channel = f"safety-{request.node.name}"
    emu_bus = can.Bus(interface="virtual", channel=channel)
    drv_bus = can.Bus(interface="virtual", channel=channel)
    emus = [EposEmulator(m.node_id, SimpleMotorBackend(m.joint)) for m in BUS1]
    group = EmulatedBusNodes(emu_bus, emus)
    yield drv_bus, emus
    group.close()
    emu_bus.shutdown()
    drv_bus.shutdown()


def _cycle(drv: EposDriver, seconds: float) -> None:
    """Run driver cycles (SYNC, read window, commands + heartbeat) for ``seconds``."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        drv.begin_cycle()
        drv.wait_samples(drv.config.period_s)
        drv.end_cycle()
        drv.send_commands()
        time.sleep(drv.config.period_s / 2)


def _fast_heartbeat_config() -> DriverConfig:
    """Heartbeat every 10 ms, consumers that trip after 300 ms: the safety tests' timing."""
    return DriverConfig(plan=PdoPlan.preset("all"), heartbeat_producer_ms=10,
                        heartbeat_consumer_ms=300)


def _running_master(bus, cfg: DriverConfig, seconds: float) -> EposDriver:
    """A driver configured, started and cycled for ``seconds`` on ``bus``."""
    drv = EposDriver({1: bus}, cfg)
    drv.configure()
    drv.start()
    _cycle(drv, seconds)
    return drv


def test_a_restarted_master_is_not_faulted_by_its_predecessors_heartbeat_trip(bus1):
    """A platform restarted on powered amplifiers within their consumer time: the new
    master is already on the bus when the amplifiers, still watching the old master,
    trip (EMCY 0x8130).  That trip is no fault of the new master (it has not commissioned
    their consumers yet): it is recorded, its configuration resets the amplifiers, and
    they enable.  (Seen in the hardware-path test: the second `platform up` on one stand-in
    went to its safe state on the first master's trip.)"""
    drv_bus, emus = bus1
    cfg = _fast_heartbeat_config()
    _running_master(drv_bus, cfg, 0.3)
    assert all(e.enabled for e in emus)
    new_bus = can.Bus(interface="virtual", channel=drv_bus.channel_id)  # the same bus
    try:
        new = EposDriver({1: new_bus}, cfg)  # on the bus, not yet producing: the old is silent
        deadline = time.monotonic() + 3.0  # the trip itself is 0.3 s
        while len(new.preexisting_emcy) < len(emus) and time.monotonic() < deadline:
            time.sleep(0.005)
        assert sorted(n for n, _ in new.preexisting_emcy) == [m.node_id for m in BUS1]
        assert all(c == int(EmcyCode.CAN_LIFE_GUARD) for _, c in new.preexisting_emcy)
        assert not new.safe
        new.configure()
        new.start()
        assert not new.safe
        assert all(e.state == DriveState.OPERATION_ENABLED for e in emus)
        new.close()
    finally:
        new_bus.shutdown()


def test_driver_commissions_the_heartbeat_consumer(bus1):
    drv_bus, emus = bus1
    drv = EposDriver({1: drv_bus}, DriverConfig(plan=PdoPlan.preset("all")))
    drv.configure()
    for e in emus:  # 0x1016.1 = master node ID << 16 | consumer time in ms (14.11)
        assert e._stored(int(Obj.CONSUMER_HEARTBEAT), 1) == \
            MASTER_NODE_ID << 16 | HEARTBEAT_CONSUMER_MS
        assert e.heartbeat_consumer_s == {MASTER_NODE_ID: HEARTBEAT_CONSUMER_MS / 1000}
        # life guarding stays off: the firmware forbids both error controls at once
        assert e._stored(int(Obj.GUARD_TIME)) == 0
    drv.close()


def test_silent_master_leaves_every_amplifier_disabled(bus1):
    """While the master cycles, its heartbeat keeps the amplifiers enabled; when it falls
    silent (killed, wedged) each one disables itself (FAULT, EMCY 0x8130) on its own."""
    drv_bus, emus = bus1
    # three consumer times: an alive master never trips them
    drv = _running_master(drv_bus, _fast_heartbeat_config(), 0.9)
    assert all(e.enabled for e in emus)
    assert all(e.stats.heartbeats >= 5 for e in emus)
    assert drv.heartbeats_sent >= 5
    t_silent = time.monotonic()
    deadline = t_silent + 3.0  # generous against a loaded host; the trip itself is 0.3 s
    while any(e.enabled for e in emus) and time.monotonic() < deadline:
        time.sleep(0.005)
    assert not any(e.enabled for e in emus)
    for e in emus:
        # the consumer's own trip is FAULT; the master, which still hears the EMCYs in this
        # test, may then command its safe state (disable voltage) before we look, so
        # SWITCH_ON_DISABLED is the same self-disable seen later (the EMCY and the timeout
        # count below are what prove that each amplifier tripped on its own)
        assert e.state in (DriveState.FAULT, DriveState.SWITCH_ON_DISABLED)
        assert int(EmcyCode.CAN_LIFE_GUARD) in e.stats.emcy_sent
        assert e.stats.heartbeat_timeouts == 1
    # the master hears the EMCYs (if it were alive, it would go safe): here it is, once its
    # receive thread has read them (the last amplifier can disable before that happens)
    deadline = time.monotonic() + 2.0
    while not drv.safe and time.monotonic() < deadline:
        time.sleep(0.005)
    assert drv.safe and any(f.code == int(EmcyCode.CAN_LIFE_GUARD) for f in drv.faults)
    drv.close()


def test_nmt_stopped_node_is_disabled(bus1):
    """A stopped node ignores control words (PDO), so it must not stay powered."""
    drv_bus, emus = bus1
    drv = EposDriver({1: drv_bus}, DriverConfig(plan=PdoPlan.preset("all")))
    drv.configure()
    drv.start()
    assert all(e.enabled for e in emus)
    victim = emus[1]
    drv_bus.send(can.Message(arbitration_id=0, data=bytes([0x02, victim.node_id]),
                             is_extended_id=False))
    deadline = time.monotonic() + 2.0
    while victim.enabled and time.monotonic() < deadline:
        time.sleep(0.002)
    assert victim.nmt_state == "STOPPED"
    assert not victim.enabled and victim.state == DriveState.SWITCH_ON_DISABLED
    assert emus[0].enabled and emus[2].enabled  # a node-addressed stop is that node's
    drv.close()


def _running_emulator(mode: AmplifierMode) -> EposEmulator:
    m = BUS1[0]
    e = EposEmulator(m.node_id, SimpleMotorBackend(m.joint))
    e.mode = mode
    e._apply_controlword(0x06)
    e._apply_controlword(0x0F)
    assert e.state == DriveState.OPERATION_ENABLED
    return e


def _run_ticks(e: EposEmulator, t: float, seconds: float) -> float:
    for k in range(int(seconds / 0.001)):
        e.advance_to(t + (k + 1) * 0.001 + 0.0005)
    return t + seconds


def test_quick_stop_ramps_at_0x6085_then_disables():
    """Velocity mode at 2000 rpm, then quick stop: the speed falls along the quick-stop
    deceleration (0x6085, EDS default 10000 rpm/s -> 0.2 s to standstill), then the power
    stage goes off (option code 2)."""
    e = _running_emulator(AmplifierMode.VELOCITY)
    e._velocity_setting_rpm = 2000
    t = _run_ticks(e, -0.0005, 0.0)
    t = _run_ticks(e, t, 1.0)
    v0 = e.sample.velocity_rpm
    assert v0 == pytest.approx(2000, abs=20)  # the velocity PI has settled
    decel = e._stored(int(Obj.QUICKSTOP_DECELERATION))
    assert decel == 10000
    e._apply_controlword(0x02)  # quick stop
    assert e.state == DriveState.QUICK_STOP_ACTIVE and e.enabled
    t = _run_ticks(e, t, 0.1)
    # half-way down the ramp (0.1 s x 10000 rpm/s = 1000 rpm less); the PI lags its
    # ramp by a few tens of rpm
    assert e.sample.velocity_rpm == pytest.approx(v0 - 0.1 * decel, abs=100)
    t = _run_ticks(e, t, 0.2)
    assert e.state == DriveState.SWITCH_ON_DISABLED and not e.enabled
    assert abs(e.sample.velocity_rpm) < 50


def test_quick_stop_in_current_mode_no_longer_drives_the_current():
    """Before: a quick stop in current mode kept the commanded current flowing (the motor
    accelerated until it hit something).  Now the quick-stop profile takes over."""
    e = _running_emulator(AmplifierMode.CURRENT)
    e._current_setting_ma = 3000
    t = _run_ticks(e, -0.0005, 0.05)
    assert e.sample.velocity_rpm > 100  # accelerating under 3 A
    e._apply_controlword(0x02)
    t = _run_ticks(e, t, 1.0)
    assert not e.enabled
    assert abs(e.sample.velocity_rpm) < 50


def test_emergency_stop_reaches_all_23_amplifiers_within_one_cycle():
    """Simulated time, five buses: the quick stop goes out on every bus at once and each
    amplifier is in quick stop before the next SYNC; then the stop is latched (commands and
    re-enabling are ignored) and every power stage ends off."""
    plan = PdoPlan.preset("seed", AmplifierMode.POSITION)
    plat = EmulatedCanPlatform(plan, 250.0, realtime=False)
    try:
        plat.bring_up()
        run_throughput_test(plat, 10)
        drv = plat.driver
        assert all(e.enabled for e in plat.emulators.values())
        assert drv.emergency_stop("test")
        assert not drv.emergency_stop("again")  # latched: one stop
        assert drv.faults[-1].reason is FaultReason.EMERGENCY_STOP
        sched = plat.scheduler
        sched.run_until(sched.now + 0.9 / drv.config.rate_hz)  # less than one period
        for e in plat.emulators.values():
            assert e.stats.quick_stop_sync == drv.estop_sync, hex(e.node_id)
            assert e.state in (DriveState.QUICK_STOP_ACTIVE, DriveState.SWITCH_ON_DISABLED)
        drv.set_command(AmplifierMode.POSITION, np.zeros(23), np.zeros(23), np.zeros(23))
        drv.enable_all()
        for _ in range(150):  # 0.6 s: the stop completes while the cycle goes on
            t = sched.now + drv.config.period_s
            drv.begin_cycle()
            sched.run_until(drv.read_deadline)
            drv.end_cycle()
            drv.send_commands()
            sched.run_until(t)
        assert not any(e.enabled for e in plat.emulators.values())
        assert drv.estop == "test" and not drv.safe
    finally:
        plat.close()


def test_hub_refuses_a_client_without_the_platform_token():
    """Before: anyone on the machine could connect to the hub and inject 20 NMT stops.  Now
    a connection without the token is closed before a single frame reaches the bus."""
    import socket

    from aaubot.platform.can.hub import FRAME, HELLO, RECORD, CanHub, HubCanBus

    hub = CanHub((1,)).start()
    try:
        rx = HubCanBus(f"{hub.port}/1", name="rx", token=hub.token)
        tx = HubCanBus(f"{hub.port}/1", name="tx", token=hub.token_hex)
        rogue = socket.create_connection(("127.0.0.1", hub.port), timeout=5)
        closed = False
        try:
            rogue.sendall(RECORD.pack(HELLO, 1, 0, 0, 0, 0, time.monotonic(),
                                      b"rogue\0\0\0"))
            for node in range(20):  # the 20 NMT "stop remote node" frames
                rogue.sendall(RECORD.pack(FRAME, 1, 0, 2, 0x000, 0, time.monotonic(),
                                          bytes([0x02, node + 2]).ljust(8, b"\0")))
            closed = rogue.recv(1) == b""
        except (ConnectionResetError, BrokenPipeError):  # the hub hung up meanwhile
            closed = True
        assert closed  # the hub hung up without a HELLO_ACK
        with pytest.raises(can.CanInitializationError):  # a wrong token: no connection
            HubCanBus(f"{hub.port}/1", name="bad", token=b"\0" * 16, connect_timeout_s=1.0)
        tx.send(can.Message(arbitration_id=0x123, data=b"ok", is_extended_id=False))
        got = []
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            m = rx.recv(timeout=0.2)
            if m is not None:
                got.append(m)
                if m.arbitration_id == 0x123:
                    break
        assert [m.arbitration_id for m in got] == [0x123]  # no NMT frame ever got through
        assert hub.rejected == 2
        tx.shutdown()
        rx.shutdown()
    finally:
        hub.close()


def test_driver_memory_does_not_grow_with_cycles():
    """Issue 13's soak: the CAN server's resident memory grew 38 % in 4 minutes.  Before,
    the driver kept a record of every cycle (``EposDriver.records``, never read: about
    250 B a cycle, 200 MB in a day at 250 Hz).  Simulated time, bus 2, 250 Hz: after 700
    cycles of warm-up, 400 more may not leave more than 20 B a cycle allocated (tracemalloc
    counts every Python allocation; the old list alone took 250; what is left settles: a
    few KiB of first-time allocations over the first thousand cycles)."""
    import gc
    import tracemalloc

    from aaubot.platform.can.timing import frame_bits

    def allocated_b() -> int:
        frame_bits.cache_clear()  # a bounded cache (65,536 frames): not growth
        gc.collect()  # the frames' reference cycles, freed at the next collection anyway
        return tracemalloc.get_traced_memory()[0]

    plan = PdoPlan.preset("seed", AmplifierMode.POSITION)
    plat = EmulatedCanPlatform(plan, 250.0, realtime=False, buses=(2,))
    try:
        plat.bring_up()
        tracemalloc.start()  # from the start: objects that are only ever replaced by new
        try:  # ones (stored readings and the like) then count as no growth
            run_throughput_test(plat, 700)  # warm-up
            before = allocated_b()
            run_throughput_test(plat, 400)
            growth_b = allocated_b() - before
        finally:
            tracemalloc.stop()
    finally:
        plat.close()
    assert growth_b < 20 * 400, growth_b
