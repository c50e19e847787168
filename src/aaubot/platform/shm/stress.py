"""Concurrent writer/reader stress of the sequence lock (test and benchmark helper).

The writer fills every field of the ``epos`` block (23 motors x 12 fields, 1.7 kB) with
the same counter value ``k`` and writes it under the lock, as fast as it can.  A reader
takes copies and checks that every field of a copy holds the same ``k``: a copy mixing
two writes - a torn read - breaks that.  A second reader copies the same bytes without
the lock (the seed's situation without its flag): the torn copies it finds show that the
check detects tearing when it happens.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from aaubot.platform.shm.layout import EPOS_DTYPE, EPOS_MOTOR_DTYPE, Segment

__all__ = ["StressResult", "fill", "consistent", "run_writer", "run_reader"]

_MOTOR_FIELDS = [n for n in EPOS_MOTOR_DTYPE.names if not n.startswith("_")]


def fill(value: np.void, k: int) -> None:
    """Every field of an ``epos`` payload := k (u8 flags: k mod 256)."""
    value["cycle"] = k
    value["stamp_ns"] = k
    motors = value["motor"]
    for name in _MOTOR_FIELDS:
        motors[name] = k & 0xFF if EPOS_MOTOR_DTYPE[name].itemsize == 1 else k


def consistent(value: np.void) -> bool:
    """All fields of the copy hold the same counter value."""
    k = int(value["cycle"])
    if int(value["stamp_ns"]) != k:
        return False
    motors = value["motor"]
    for name in _MOTOR_FIELDS:
        want = k & 0xFF if EPOS_MOTOR_DTYPE[name].itemsize == 1 else k
        if not np.all(motors[name] == want):
            return False
    return True


@dataclass(frozen=True)
class StressResult:
    reads: int
    torn: int  # copies whose fields disagree
    distinct_values: int  # how many different writes the reader saw
    overlapped: int  # locked reads during which the writer wrote (they retried)
    seconds: float


def run_writer(name: str, seconds: float, ready=None) -> int:
    """Write k = 1, 2, ... into ``epos`` for ``seconds``; returns the writes done."""
    seg = Segment.attach(name)
    rec = seg.record("epos")
    value = np.zeros(1, EPOS_DTYPE)[0]
    if ready is not None:
        ready.wait()
    end = time.monotonic() + seconds
    k = 0
    while True:
        k += 1
        fill(value, k)
        rec.write(value)
        if not k % 64 and time.monotonic() > end:
            break
    del rec, value
    seg.close()
    return k


STRESS_READ_TIMEOUT_S = 2.0
"""The locked reader's patience: the stress writer writes back to back, so whenever the OS
deschedules it, it is most likely mid-write (counter odd), and with three busy processes on
two cores that can last tens of milliseconds -- longer than the platform's 50 ms stuck-writer
timeout, which a 250 Hz server never comes near (and which has its own test)."""


def run_reader(name: str, seconds: float, locked: bool, ready=None) -> StressResult:
    """Read ``epos`` for ``seconds`` with (``locked``) or without the sequence lock."""
    seg = Segment.attach(name, readonly=True)
    rec = seg.record("epos")
    raw = np.frombuffer(seg.buffer, EPOS_DTYPE, count=1, offset=rec.offset + 8)
    if ready is not None:
        ready.wait()
    t0 = time.monotonic()
    end = t0 + seconds
    reads = torn = overlapped = 0
    seen: set[int] = set()
    while time.monotonic() < end:
        for _ in range(32):
            if locked:
                before = rec.sequence
                value, seq = rec.read(STRESS_READ_TIMEOUT_S)
                if seq != before:
                    overlapped += 1
            else:
                value = raw.copy()[0]
            reads += 1
            if not consistent(value):
                torn += 1
            seen.add(int(value["cycle"]))
    result = StressResult(reads, torn, len(seen), overlapped, time.monotonic() - t0)
    del rec, raw, value
    seg.close()
    return result
