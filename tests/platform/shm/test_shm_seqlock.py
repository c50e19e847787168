"""Shared-memory layout, sequence lock and command ring."""

from __future__ import annotations

import multiprocessing as mp
import os

import numpy as np
import pytest

from aaubot.platform.shm.layout import (
    EPOS_DTYPE,
    LAYOUT_VERSION,
    MAGIC,
    RING_SLOTS,
    SEGMENT_SIZE,
    Segment,
    ShmLayoutError,
    describe_layout,
)
from aaubot.platform.shm.ring import CommandRingReader, CommandRingWriter
from aaubot.platform.shm.seqlock import TornReadError
from aaubot.platform.shm.stress import consistent, fill, run_reader, run_writer
from aaubot.robot.wiring import N_MOTORS
from aaubot.robotio.interface import AmplifierMode, CommandSet


@pytest.fixture
def segment():
    name = f"test-{os.getpid()}-{np.random.default_rng(0).integers(1 << 30)}"
    seg = Segment.create(name, replace=True)
    seg.name = name
    yield seg
    seg.close()


def test_header_and_attach(segment):
    other = Segment.attach(segment.name, readonly=True)
    assert bytes(other.header["magic"]) == MAGIC
    assert int(other.header["version"]) == LAYOUT_VERSION
    assert int(other.header["segment_size"]) == SEGMENT_SIZE == segment.path.stat().st_size
    # the period is stored in ns: 4 ms exactly (seed 250 Hz)
    assert other.period_s == pytest.approx(0.004, abs=1e-12)
    value = segment.read("cycle")
    value["cycle"] = 42
    segment.write("cycle", value)
    assert int(other.read("cycle")["cycle"]) == 42
    with pytest.raises(ShmLayoutError, match="read-only"):
        other.write("cycle", value)
    blocks = {b["name"]: b for b in describe_layout()["blocks"]}
    for b in blocks.values():  # every record 8-byte aligned (atomic counters)
        assert b["offset"] % 8 == 0 and b["record_size"] % 8 == 0
    assert blocks["commands"]["count"] == RING_SLOTS
    other.close()


def test_attach_refuses_foreign_or_missing(segment):
    with pytest.raises(ShmLayoutError, match="no platform shared memory"):
        Segment.attach("does-not-exist-xyz")
    with pytest.raises(ShmLayoutError, match="exists already"):
        Segment.create(segment.name)
    segment.buffer[8:12] = (LAYOUT_VERSION + 1).to_bytes(4, "little")
    with pytest.raises(ShmLayoutError, match="layout version"):
        Segment.attach(segment.name)
    segment.buffer[8:12] = LAYOUT_VERSION.to_bytes(4, "little")
    segment.buffer[0:8] = b"NOTOURS!"
    with pytest.raises(ShmLayoutError, match="bad magic"):
        Segment.attach(segment.name)


def test_consistency_check_detects_a_torn_copy():
    # the detector of the stress test: a copy whose halves come from two writes fails
    a = np.zeros(1, EPOS_DTYPE)[0]
    b = np.zeros(1, EPOS_DTYPE)[0]
    fill(a, 7)
    fill(b, 8)
    assert consistent(a) and consistent(b)
    mixed = np.frombuffer(a.tobytes()[:900] + b.tobytes()[900:], EPOS_DTYPE)[0]
    assert not consistent(mixed)


def test_stuck_writer_is_reported(segment):
    rec = segment.record("epos")
    rec.begin()  # a writer that died inside its write leaves the counter odd
    with pytest.raises(TornReadError, match="writer stuck or dead"):
        rec.read(timeout_s=0.02)
    rec.commit()
    value, seq = rec.read()
    assert seq == 2


def test_concurrent_writer_and_readers_multi_process(segment):
    """One writer process, a locked and an unlocked reader process, 2.5 s.

    Locked reads must never be torn; the unlocked reader on the same bytes must see torn
    copies (proof that tearing happens and that the check catches it), and the locked
    reader must have seen many different writes (the processes really overlapped)."""
    ctx = mp.get_context("spawn")
    # the three start together once all are attached (spawned interpreters take a second
    # or more each to import on a loaded machine: without the barrier the overlap shrank
    # and the test failed now and then)
    with ctx.Manager() as mgr, ctx.Pool(3) as pool:
        ready = mgr.Barrier(3)
        writer = pool.apply_async(run_writer, (segment.name, 2.6, ready))
        locked = pool.apply_async(run_reader, (segment.name, 2.4, True, ready))
        unlocked = pool.apply_async(run_reader, (segment.name, 2.4, False, ready))
        writes = writer.get(timeout=60)
        locked_result = locked.get(timeout=60)
        unlocked_result = unlocked.get(timeout=60)
    assert writes > 1000
    assert locked_result.torn == 0
    # a reader that overlapped only a handful of writes would prove nothing: demand that
    # it saw at least 20 different values (measured: ~150 in 1.8 s on 2 loaded cores)
    assert locked_result.distinct_values >= 20
    assert locked_result.overlapped >= 1
    # without the lock the same bytes tear (measured: ~3 % of copies); >= 1 is the claim
    assert unlocked_result.torn >= 1


def _command(k: float) -> CommandSet:
    modes = np.full(N_MOTORS, int(AmplifierMode.POSITION))
    return CommandSet(modes, np.full(N_MOTORS, k), np.zeros(N_MOTORS), np.zeros(N_MOTORS))


def test_command_ring_newest_wins_and_counts_skips(segment):
    writer = CommandRingWriter(segment)
    reader = CommandRingReader(segment)
    assert reader.take_newest() is None  # head == tail
    writer.push(_command(0.1), for_cycle=1)
    got = reader.take_newest()
    assert got.number == 1 and got.for_cycle == 1 and got.skipped == 0
    np.testing.assert_array_equal(got.command.position_rad, np.full(N_MOTORS, 0.1))
    assert reader.take_newest() is None
    for k in range(RING_SLOTS + 3):  # more than a lap: the newest is still whole
        writer.push(_command(k), for_cycle=10 + k)
    got = reader.take_newest()
    assert got.number == RING_SLOTS + 4
    assert got.skipped == RING_SLOTS + 2
    np.testing.assert_array_equal(got.command.position_rad, np.full(N_MOTORS, RING_SLOTS + 2))
    head, pid, _ = reader.head()
    assert head == got.number and pid == os.getpid()
    writer.detach()
    assert reader.head()[1] == 0
