"""Simulated bus (arbitration, bit time) and the PDO plan of seed App. J / K."""

from __future__ import annotations

import can
import pytest

from aaubot.platform.can.plan import BUSES, COB_CONTROLWORD, Measurement, PdoPlan, TxPdo
from aaubot.platform.can.simbus import CanScheduler, SimCanEndpoint, SimulatedCanBus
from aaubot.platform.can.timing import frame_bits
from aaubot.robot.joints import ACTUATED, DUAL_MOTOR, Joint
from aaubot.robot.wiring import MOTORS_BY_INDEX, motors_of_joint
from aaubot.robotio.interface import AmplifierMode


def _msg(cid: int, data: bytes = b"") -> can.Message:
    return can.Message(arbitration_id=cid, data=data, is_extended_id=False)


def _bus():
    sched = CanScheduler()
    bus = SimulatedCanBus(sched, trace=True)
    return sched, bus


def test_lowest_identifier_wins_and_frames_serialise():
    sched, bus = _bus()
    a = SimCanEndpoint(bus, "a", fifo=False, queue_messages=False)
    b = SimCanEndpoint(bus, "b", fifo=False, queue_messages=False)
    seen = []
    rx = SimCanEndpoint(bus, "rx", queue_messages=False)
    rx.add_listener(lambda m: seen.append((m.arbitration_id, m.timestamp)))
    frames = [(a, 0x300, b"\x01" * 8), (b, 0x182, b"\x55" * 8), (a, 0x201, b"\x00" * 4)]
    for ep, cid, data in frames:
        ep.send(_msg(cid, data))
    sched.run_until(0.01)
    assert [cid for cid, _ in seen] == [0x182, 0x201, 0x300]
    # Each frame ends (EOF) 3 IFS bits before the next may start; 1 us per bit.
    t = 0.0
    for (cid, t_end), data in zip(seen, (b"\x55" * 8, b"\x00" * 4, b"\x01" * 8), strict=True):
        bits = frame_bits(cid, data)
        assert t_end == pytest.approx(t + (bits - 3) * 1e-6, abs=1e-12)  # float sums only
        t += bits * 1e-6
    assert bus.stats.busy_s == pytest.approx(t, abs=1e-12)
    for ep in (a, b, rx):
        ep.shutdown()


def test_fifo_transmitter_blocks_its_own_lower_ids():
    # A USB-CAN adapter sends in order: its 0x100 waits behind its own 0x300, and a
    # node's 0x200 (priority mailbox) wins against the head 0x300.
    sched, bus = _bus()
    host = SimCanEndpoint(bus, "host", fifo=True, queue_messages=False)
    node = SimCanEndpoint(bus, "node", fifo=False, queue_messages=False)
    host.send(_msg(0x300))
    host.send(_msg(0x100))
    node.send(_msg(0x200))
    sched.run_until(0.01)
    # Both queued at t = 0: arbitration at 0 sees heads 0x300 (host) and 0x200 (node).
    assert [r.arbitration_id for r in bus.trace] == [0x200, 0x300, 0x100]
    host.shutdown()
    node.shutdown()


def test_pending_frame_is_replaced_by_mailbox_update():
    sched, bus = _bus()
    ep = SimCanEndpoint(bus, "n", fifo=False, queue_messages=False)
    blocker = SimCanEndpoint(bus, "x", queue_messages=False)
    blocker.send(_msg(0x080))
    ep.send(_msg(0x185, b"\x01"))
    assert ep.submit_replacing(_msg(0x185, b"\x02")) is True
    sched.run_until(0.01)
    assert [(r.arbitration_id, r.data) for r in bus.trace] == [(0x080, b""), (0x185, b"\x02")]
    ep.shutdown()
    blocker.shutdown()


def test_bus_off_endpoint_raises_can_error():
    sched, bus = _bus()
    ep = SimCanEndpoint(bus, "n")
    ep.bus_off = True
    with pytest.raises(can.CanError):
        ep.send(_msg(0x80))
    ep.shutdown()


# ---- the plan ------------------------------------------------------------------------------

def test_every_joint_commanded_once_per_mode_on_its_own_bus():
    for mode in (AmplifierMode.POSITION, AmplifierMode.VELOCITY, AmplifierMode.CURRENT):
        plan = PdoPlan(mode)
        joints = [j for f in plan.command_frames for j in f.joints]
        assert sorted(joints) == sorted(ACTUATED)
        for f in plan.command_frames:
            assert f.dlc <= 8
            assert {m.can_bus for m in f.motors} == {f.bus}


def test_table_j_frame_ids_and_lengths():
    vel = {f.cob_id: f.dlc for f in PdoPlan(AmplifierMode.VELOCITY).command_frames}
    assert vel == {0x201: 8, 0x202: 4, 0x203: 8, 0x204: 8, 0x205: 8, 0x206: 8, 0x207: 8,
                   0x208: 4, 0x209: 8, 0x20A: 4}  # Table J.1
    cur = {f.cob_id: f.dlc for f in PdoPlan(AmplifierMode.CURRENT).command_frames}
    assert cur == {0x401: 6, 0x402: 8, 0x403: 8, 0x404: 6, 0x405: 6}  # Table J.3


def test_rx_mapping_offsets_and_dual_joints_share_bytes():
    plan = PdoPlan(AmplifierMode.CURRENT)
    families = (AmplifierMode.VELOCITY, AmplifierMode.POSITION, AmplifierMode.CURRENT)
    for m in MOTORS_BY_INDEX:
        *slots, control = plan.rx_mappings(m)
        assert [p.number for p in (*slots, control)] == [1, 2, 3, 4]
        for rx, family in zip(slots, families, strict=True):
            frame = plan.command_frame_of(m.joint, family)
            assert rx.cob_id == frame.cob_id
            # fillers occupy exactly the bytes before this joint's slot (deviation C3)
            assert sum(bits for _, _, bits in rx.entries[:-1]) // 8 == frame.offset_of(m.joint)
        # control word, then fillers up to this amplifier's mode byte 0x6060 (P1)
        assert control.cob_id == COB_CONTROLWORD
        assert control.entries[0] == (0x6040, 0, 16) and control.entries[-1] == (0x6060, 0, 8)
        assert control.dlc == PdoPlan.mode_byte_offset(m) + 1 <= PdoPlan.controlword_dlc(
            m.can_bus)
    offsets = {}
    for m in MOTORS_BY_INDEX:  # every amplifier of a bus has its own mode byte
        offsets.setdefault(m.can_bus, set()).add(PdoPlan.mode_byte_offset(m))
    assert all(o == set(range(2, 2 + len(o))) for o in offsets.values())
    for j in DUAL_MOTOR:
        a, b = motors_of_joint(j)
        assert plan.rx_mappings(a)[:3] == plan.rx_mappings(b)[:3]


def test_mixed_plan_sends_the_frames_of_each_family_in_use():
    # strategy B's default: masters velocity, slaves of the dual joints and the torso
    # joints 16, 17 in current mode
    modes = [AmplifierMode.CURRENT if m.unit == 2 or m.joint in (Joint.WAIST_ROLL,
                                                                 Joint.WAIST_PITCH)
             else AmplifierMode.VELOCITY for m in MOTORS_BY_INDEX]
    plan = PdoPlan(tuple(modes))
    assert plan.uniform_mode is None and plan.position_mode is AmplifierMode.POSITION
    ids = [f.cob_id for f in plan.command_frames]
    # J.1: every frame with a velocity joint (0x20A carries only waist pitch: current)
    assert [i for i in ids if i < 0x300] == list(range(0x201, 0x20A))
    # J.3: every frame has a current joint (the slaves of 3, 4, 5, 10, 11, 12; 16, 17),
    # one per bus
    assert [i for i in ids if i >= 0x400] == [0x401, 0x402, 0x403, 0x404, 0x405]
    vel = PdoPlan(AmplifierMode.VELOCITY)
    mixed = {b.bus: b for b in plan.budget(250.0)}
    base = {b.bus: b for b in vel.budget(250.0)}
    for bus in BUSES:  # one current frame more per bus; bus 1 drops 0x20A (waist pitch)
        assert mixed[bus].frames_per_cycle - base[bus].frames_per_cycle == (
            0 if bus == 1 else 1)
    # at run time the supervisor's hold switches to J.2 only
    hold = plan.command_frames_for(AmplifierMode.POSITION)
    assert [f.cob_id for f in hold] == list(range(0x301, 0x30B))
    with pytest.raises(ValueError, match="J.2"):
        PdoPlan((AmplifierMode.POSITION,) * 22 + (AmplifierMode.PROFILE_POSITION,))


def test_budget_counts_and_presets():
    seed = PdoPlan.preset("seed")
    b = {x.bus: x for x in seed.budget(250.0)}
    # bus 2: SYNC + 5 amplifiers x 3 TxPDOs + 2 position frames + 1 control frame of
    # 2 + 5 bytes (control word + five mode bytes, P1); worst-case bits from C1's stuffing
    # floor((34 + 8n - 1) / 4) + 13 trailing bits: 0 -> 55, 7 -> 125, 8 -> 135
    assert b[2].frames_per_cycle == 1 + 15 + 2 + 1
    assert b[2].bits_per_cycle_worst == 55 + 15 * 135 + 2 * 135 + 125
    assert b[1].frames_per_cycle == 1 + 9 + 2 + 1  # bus 1: 3 waist amplifiers
    assert seed.max_rate_hz() == pytest.approx(1e6 / 2475, rel=1e-12)
    all_ = PdoPlan.preset("all")
    assert all_.measurements == frozenset(Measurement)  # nothing switched off
    assert all_.max_rate_hz() > 500.0 > seed.max_rate_hz()
    assert PdoPlan.for_measurements({Measurement.POSITION}).tx_pdos == (TxPdo.TX1,)
    assert PdoPlan.for_measurements({Measurement.CURRENT, Measurement.POSITION,
                                     Measurement.ABSOLUTE}).tx_pdos == (TxPdo.TX3,)
    assert len(BUSES) == 5


def test_profile_position_needs_two_control_words():
    plan = PdoPlan(AmplifierMode.PROFILE_POSITION)
    assert plan.controlwords_per_cycle == 2
    assert plan.setpoint_object[0] == 0x607A
