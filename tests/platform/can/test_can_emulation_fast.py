"""The emulation's shortcuts change nothing on the wire (issue 12): the fixed-point tick
skip and the RxPDO fast path give the same bus trace as the full computation, the data
store stays what SDO reads see, and the heartbeat consumers judge a lagging emulation by
the bus it has processed, not by the wall clock."""

from __future__ import annotations

import struct
import time

import pytest

from aaubot.platform.can import epos_emulator
from aaubot.platform.can.epos_driver import DriverConfig
from aaubot.platform.can.epos_emulator import (
    EmulatedBusNodes,
    EposEmulator,
    SimpleMotorBackend,
    node_transmitter,
)
from aaubot.platform.can.od import DriveState, Obj
from aaubot.platform.can.plan import PdoPlan
from aaubot.platform.can.selftest import EmulatedCanPlatform, run_throughput_test
from aaubot.platform.can.simbus import CanScheduler, SimCanEndpoint, SimulatedCanBus
from aaubot.robot.wiring import MOTORS_BY_INDEX

BUS = 4  # five amplifiers, the left leg; the ramp moves the left arm on bus 2 (not here)


def _run(monkeypatch, *, rest: bool, cycles: int = 60):
    """Bus 4 in simulated time, heartbeats off (their phase comes from the threaded
    bring-up); returns the trace after bring-up (times relative to its start), the tick
    count and the platform's emulators."""
    ticks = {"n": 0}
    real_tick = EposEmulator._tick

    def counting_tick(self):
        ticks["n"] += 1
        real_tick(self)

    monkeypatch.setattr(EposEmulator, "_tick", counting_tick)
    if not rest:  # the reference: the backend never reports itself settled
        monkeypatch.setattr(SimpleMotorBackend, "settled", property(lambda self: False))
    plan = PdoPlan.preset("seed")
    cfg = DriverConfig(plan=plan, rate_hz=250.0, watchdog_cycles=0, heartbeat_producer_ms=0,
                       heartbeat_consumer_ms=0)
    p = EmulatedCanPlatform(plan, 250.0, realtime=False, buses=(BUS,), trace=True,
                            driver_config=cfg)
    try:
        p.bring_up()
        bus = p.system.buses[BUS]
        n0, t0 = len(bus.trace), p.scheduler.now
        ticks["n"] = 0
        # a step on one motor mid-run: the others hold (at rest), this one moves
        moved = next(m for m in MOTORS_BY_INDEX if m.can_bus == BUS)

        def command(t):
            q = p.driver.joint_readings()["joint_position_rad"].copy()
            q[~(q == q)] = 0.0
            if t > 0.08:
                q[moved.joint.index] += 0.002  # ~400 qc at the motor: no following error
            return q

        result = run_throughput_test(p, cycles, command=command)
        trace = [(round(r.t_start_s - t0, 9), round(r.t_end_s - t0, 9), r.transmitter,
                  r.arbitration_id, r.data) for r in bus.trace[n0:]]
        emus = {m.node_id: p.emulators[m.node_id] for m in MOTORS_BY_INDEX
                if m.can_bus == BUS}
        states = {n: (e.state, e.sample, e._position_setting_qc) for n, e in emus.items()}
        stored = {n: e.node.get_data(int(Obj.POSITION_MODE_SETTING), 0)
                  for n, e in emus.items()}
        return trace, ticks["n"], result, states, stored
    finally:
        p.close()
        monkeypatch.undo()


def test_fixed_point_skip_and_rxpdo_fast_path_leave_the_trace_unchanged(monkeypatch):
    fast = _run(monkeypatch, rest=True)
    full = _run(monkeypatch, rest=False)
    trace_fast, ticks_fast, res_fast, states_fast, stored_fast = fast
    trace_full, ticks_full, res_full, states_full, stored_full = full
    assert len(trace_fast) > 1000  # 60 cycles of SYNC, 15 TxPDOs, commands
    assert trace_fast == trace_full  # every frame: start/end to 1 ns, sender, id, data
    assert states_fast == states_full
    assert res_fast.lost_samples == res_full.lost_samples == 0
    # the reference ran every 1 ms tick of five amplifiers (60 cycles of 4 ms); the skip
    # ran a fraction of them (the held motors rest, the stepped one settles)
    assert ticks_full >= 5 * 60 * 4 - 5
    assert ticks_fast < 0.5 * ticks_full
    # the fast path's data store is what an SDO read returns: the live set-point
    for n, (_, _, setting) in states_fast.items():
        assert struct.unpack("<i", stored_fast[n])[0] == setting, hex(n)


def test_heartbeat_consumer_waits_for_a_lagging_emulation():
    """Real time, the scheduler's loop not running (an emulation that lags behind the wall
    clock): the frames already queued are not yet "on the amplifier's side", so the
    consumer does not trip; once the emulation has processed them, the silence counts."""
    sched = CanScheduler(realtime=True)
    bus = SimulatedCanBus(sched, "can1")
    ep = SimCanEndpoint(bus, "epos", fifo=False, transmitter_of=node_transmitter,
                        queue_messages=False)
    m = next(m for m in MOTORS_BY_INDEX if m.can_bus == 1)
    e = EposEmulator(m.node_id, SimpleMotorBackend(m.joint))
    group = EmulatedBusNodes(ep, [e])
    try:
        with sched.lock:
            e._configure_consumers({1: (0x7F << 16) | 100})  # master 0x7F, 100 ms
            e._hb_last[0x7F] = time.monotonic()  # a heartbeat just processed
        # the boot-up frame waits in the event queue: the emulation lags from here on
        assert sched.processed_time() < time.monotonic()
        time.sleep(0.35)  # > 3 consumer times of wall clock, ~70 timer checks
        assert e.stats.heartbeat_timeouts == 0
        assert e.state == DriveState.SWITCH_ON_DISABLED  # (not FAULT)
        sched.run_pending()  # the emulation catches up: the master has been silent since
        deadline = time.monotonic() + 2.0
        while e.stats.heartbeat_timeouts == 0 and time.monotonic() < deadline:
            time.sleep(0.005)
        assert e.stats.heartbeat_timeouts == 1
        assert e.state == DriveState.FAULT
    finally:
        group.close()
        ep.shutdown()


def test_processed_time_is_the_first_pending_event_or_the_clock():
    wall = time.monotonic()
    sched = CanScheduler(realtime=True, start_time_s=wall - 2.0)  # last event 2 s ago
    assert sched.processed_time() == pytest.approx(wall, abs=0.05)
    sched.call_at(wall - 1.0, lambda: None)  # due a second ago, not yet run
    assert sched.processed_time() == pytest.approx(wall - 1.0, abs=1e-9)
    sched.run_pending()
    assert sched.processed_time() >= wall


def test_heartbeat_timer_is_shared_by_the_groups_of_one_scheduler():
    sched = CanScheduler(realtime=True)
    groups = []
    eps = []
    for b in (1, 5):
        bus = SimulatedCanBus(sched, f"can{b}")
        ep = SimCanEndpoint(bus, "epos", fifo=False, transmitter_of=node_transmitter,
                            queue_messages=False)
        m = next(m for m in MOTORS_BY_INDEX if m.can_bus == b)
        groups.append(EmulatedBusNodes(ep, [EposEmulator(m.node_id,
                                                         SimpleMotorBackend(m.joint))]))
        eps.append(ep)
    try:
        timer = epos_emulator._HeartbeatTimer._timers[id(sched.lock)]
        assert set(map(id, timer.groups)) == set(map(id, groups))
    finally:
        for g, ep in zip(groups, eps, strict=True):
            g.close()
            ep.shutdown()
