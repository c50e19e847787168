"""Sequence lock over one record of shared memory (replaces the seed's ``locked`` flag, 4.3).

A record is ``[seq: u64][payload]``.  The single writer of a record does::

    seq += 1          # odd: write in progress
    payload = value
    seq += 1          # even: consistent

and a reader copies the payload between two reads of ``seq`` and retries while the first
read is odd or the two differ.  Readers never block the writer (the seed's flag made a
reader skip the data; here it retries a few microseconds later) and a reader that gets a
copy knows it is whole: no mixed MSB/LSB (seed 4.3).

Memory ordering: on x86-64 (total store order) aligned 8-byte stores and loads are atomic
and neither stores nor loads are reordered with each other, which is what the protocol
needs; numpy's element assignment of an aligned ``uint64`` is one such store.  On a weakly
ordered CPU (ARM) fences would be needed, which pure Python cannot emit: :func:`check_cpu`
refuses those (deviation M2).
"""

from __future__ import annotations

import platform
import time

import numpy as np

from aaubot.errors import AaubotError

__all__ = ["SEQ_BYTES", "SeqlockRecord", "TornReadError", "check_cpu"]

SEQ_BYTES = 8
"""Size of the sequence counter in front of every record."""

_TSO_MACHINES = {"x86_64", "amd64", "i686", "i386", "x86"}


class TornReadError(AaubotError):
    """A reader could not get a consistent copy within its retry budget (a writer that
    died mid-write leaves the counter odd forever)."""


def check_cpu() -> None:
    """Refuse CPUs whose memory model the pure-Python seqlock does not cover (M2)."""
    machine = platform.machine().lower()
    if machine not in _TSO_MACHINES:
        raise AaubotError(f"the shared-memory sequence lock needs a total-store-order CPU "
                          f"(x86-64); this is {machine!r} (deviation M2)")


class SeqlockRecord:
    """One sequence-locked record inside a shared buffer.

    ``buffer`` is a writable (writer) or read-only (reader) buffer of the whole segment;
    ``offset`` is where the record's counter starts (8-byte aligned); ``dtype`` is the
    payload's numpy structured dtype."""

    __slots__ = ("_seq", "_payload", "dtype", "offset")

    def __init__(self, buffer, offset: int, dtype: np.dtype):
        if offset % 8:
            raise ValueError(f"seqlock record at offset {offset} is not 8-byte aligned")
        self.dtype = np.dtype(dtype)
        self.offset = offset
        self._seq = np.frombuffer(buffer, dtype="<u8", count=1, offset=offset)
        self._payload = np.frombuffer(buffer, dtype=self.dtype, count=1,
                                      offset=offset + SEQ_BYTES)

    @property
    def size(self) -> int:
        """Bytes taken in the segment: counter + payload."""
        return SEQ_BYTES + self.dtype.itemsize

    @property
    def sequence(self) -> int:
        """The counter: even = consistent, odd = being written; /2 = writes so far."""
        return int(self._seq[0])

    # ---- writer ------------------------------------------------------------------------
    def write(self, value: np.ndarray | np.void) -> None:
        """Replace the whole payload (one writer per record)."""
        seq = self._seq
        s = int(seq[0])
        seq[0] = s + 1
        self._payload[0] = value
        seq[0] = s + 2

    def begin(self) -> np.void:
        """Open a write in place: returns the payload record to fill field by field;
        :meth:`commit` closes it.  Cheaper than :meth:`write` for partial updates."""
        self._seq[0] = int(self._seq[0]) | 1
        return self._payload[0]

    def commit(self) -> None:
        s = int(self._seq[0])
        if not s & 1:
            raise RuntimeError("commit() without begin()")
        self._seq[0] = s + 1

    # ---- reader ------------------------------------------------------------------------
    def read(self, timeout_s: float = 0.05) -> tuple[np.void, int]:
        """A consistent copy of the payload and the counter it was taken at.

        Retries while a write is in progress; after ``timeout_s`` of never finding the
        record quiet, :class:`TornReadError` (the writer is stuck or died mid-write)."""
        seq = self._seq
        payload = self._payload
        deadline = None
        spins = 0
        while True:
            s1 = int(seq[0])
            if not s1 & 1:
                copy = payload.copy()
                if int(seq[0]) == s1:
                    return copy[0], s1
            spins += 1
            if spins > 64:
                now = time.monotonic()
                if deadline is None:
                    deadline = now + timeout_s
                elif now > deadline:
                    raise TornReadError(f"shared-memory record at offset {self.offset} "
                                        f"stayed in a write for {timeout_s:g} s "
                                        f"(counter {s1}): writer stuck or dead")
                time.sleep(0)  # let the writer run (2-core machine)

    def read_raw(self, timeout_s: float = 0.05) -> bytes:
        """The consistent payload as bytes (for the TCP mirror)."""
        value, _ = self.read(timeout_s)
        return value.tobytes()
