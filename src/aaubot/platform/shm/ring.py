"""The command ring buffer between the controller and the actuator server (seed 4.5).

Preallocated (:data:`~aaubot.platform.shm.layout.RING_SLOTS` records in the segment, as
the seed's soft real-time target demands), one producer (the controller's
:class:`~aaubot.platform.robotio.ShmRobotIO`) and one consumer (the actuator server).
The producer fills slot ``head % N`` (its own sequence lock) and then publishes
``head + 1``; the consumer compares ``head`` with its ``tail`` - the seed's "head pointer
and tail pointer are not equal" - and takes the newest command: one command set per
cycle goes to the buses, older unread ones are counted as skipped (a command set is a
complete state, not a delta, so dropping an overtaken one loses nothing).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np

from aaubot.platform.shm.layout import COMMAND_DTYPE, RING_SLOTS, Segment
from aaubot.robotio.interface import CommandSet

__all__ = ["CommandRingWriter", "CommandRingReader", "RingCommand", "encode_command",
           "decode_command", "poll_interval_s"]


def poll_interval_s(fastest_s: float, waited_s: float) -> float:
    """How long a poll of the segment sleeps: ``fastest_s`` while a real-time answer is
    due, then a tenth of the time waited so far, at most 1 ms -- a lockstep stand-in keeps
    a reader waiting for tens of ms, and polling it at the fastest rate took the CPU that
    the processes doing the work need (11 ms per 79-ms lockstep cycle, docs/platform.md)."""
    return min(1e-3, max(fastest_s, 0.1 * waited_s))


@dataclass(frozen=True)
class RingCommand:
    """One command taken from the ring."""

    number: int
    for_cycle: int
    stamp_ns: int
    command: CommandSet
    skipped: int  # older commands overtaken by this one


def encode_command(command: CommandSet, number: int, for_cycle: int) -> np.void:
    rec = np.zeros(1, COMMAND_DTYPE)[0]
    rec["number"] = number
    rec["for_cycle"] = for_cycle
    rec["stamp_ns"] = time.monotonic_ns()
    rec["mode"] = np.asarray(command.mode, dtype=np.int8)
    rec["position_rad"] = command.position_rad
    rec["velocity_rad_s"] = command.velocity_rad_s
    rec["current_a"] = command.current_a
    return rec


def decode_command(rec: np.void) -> CommandSet:
    return CommandSet(rec["mode"].astype(int), rec["position_rad"].copy(),
                      rec["velocity_rad_s"].copy(), rec["current_a"].copy())


class CommandRingWriter:
    """The producer side (one per segment: the controller)."""

    def __init__(self, segment: Segment):
        self.segment = segment
        self._head_rec = segment.record("ring_head")
        self._slots = segment.records("commands")
        head, _ = self._head_rec.read()
        self.head = int(head["head"])

    def push(self, command: CommandSet, for_cycle: int) -> int:
        """Write ``command`` into the next slot and publish it; returns its number."""
        number = self.head + 1
        self._slots[self.head % RING_SLOTS].write(encode_command(command, number, for_cycle))
        self.head = number
        self.heartbeat()
        return number

    def heartbeat(self) -> None:
        rec = np.zeros(1, self._head_rec.dtype)[0]
        rec["head"] = self.head
        rec["controller_pid"] = os.getpid()
        rec["heartbeat_ns"] = time.monotonic_ns()
        self._head_rec.write(rec)

    def detach(self) -> None:
        """The controller leaves: pid 0 tells the servers nobody commands any more."""
        rec = np.zeros(1, self._head_rec.dtype)[0]
        rec["head"] = self.head
        rec["controller_pid"] = 0
        rec["heartbeat_ns"] = time.monotonic_ns()
        self._head_rec.write(rec)


class CommandRingReader:
    """The consumer side (the actuator server)."""

    def __init__(self, segment: Segment):
        self._head_rec = segment.record("ring_head")
        self._slots = segment.records("commands")
        head, _ = self._head_rec.read()
        self.tail = int(head["head"])  # start after what is already there

    def head(self) -> tuple[int, int, int]:
        """(head, controller pid, controller heartbeat ns)."""
        rec, _ = self._head_rec.read()
        return int(rec["head"]), int(rec["controller_pid"]), int(rec["heartbeat_ns"])

    def take_newest(self) -> RingCommand | None:
        """The newest unread command (None if head == tail)."""
        head, _, _ = self.head()
        if head == self.tail:
            return None
        rec, _ = self._slots[(head - 1) % RING_SLOTS].read()
        if int(rec["number"]) != head:  # overwritten meanwhile: a full lap ahead
            for _ in range(RING_SLOTS):
                head, _, _ = self.head()
                rec, _ = self._slots[(head - 1) % RING_SLOTS].read()
                if int(rec["number"]) == head:
                    break
        skipped = head - self.tail - 1
        self.tail = head
        return RingCommand(int(rec["number"]), int(rec["for_cycle"]), int(rec["stamp_ns"]),
                           decode_command(rec), skipped)
