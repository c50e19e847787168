"""Lorenz Messtechnik strain-gauge amplifier protocol (seed 4.7, docs/platform-serial.md).

Two formats share one RS485 line (115200 baud 8N1, seed 4.7.2):

* the *normal Lorenz mode* telegram (seed Fig. 4.10)::

      STX | command | address to | address from | n | n parameters | checksum | weighted

  ``checksum`` is the 8-bit sum of the payload (command .. last parameter); ``weighted``
  is the running sum of those partial sums, "a sum of sums" (seed 4.7.1), where a carry
  out of bit 7 is added back in (end-around carry, as in the only open implementation we
  know; *unverified* on hardware, deviation S1).  Both are computed before stuffing;
  then every 0x02 after the STX is doubled.
* the *speed-optimised streaming mode* (SOSM) frame, 5 bytes without checksum (seed
  Fig. 4.11): channel A (shear bridge, I16), channel B (bending bridge, I16), sync counter
  (U8, +1 per frame, wraps at 255); 0x02 doubled as in the telegrams.  The byte order of
  the values is not in the seed; big-endian is assumed (S1).

:class:`LorenzStreamParser` reads both from one byte stream: a doubled ``02 02`` is one
data byte 0x02, a lone ``02`` followed by any other byte starts a telegram.  SOSM frames
are synchronised on three consecutive counters (seed 4.7.2) and every byte the parser
cannot use is reported as an event with its offset, never as an exception.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from dataclasses import dataclass
from enum import Enum, IntEnum

from aaubot.errors import ProtocolError

__all__ = [
    "STX", "HOST_ADDRESS", "BROADCAST_ADDRESS", "SOSM_FRAME_BYTES", "STOP_SEQUENCE",
    "LorenzCommand", "LorenzError", "SosmChannels", "SosmRate", "Telegram",
    "SosmFrame", "StreamIssueKind", "StreamIssue", "SyncAcquired", "ReceivedTelegram",
    "StreamEvent",
    "checksums", "stuff", "unstuff", "encode_sosm_frame", "decode_sosm_frame",
    "sosm_start_parameters", "parse_sosm_start_parameters", "LorenzStreamParser",
]

STX = 0x02
"""Start of a telegram; doubled wherever it occurs as data (seed 4.7.1)."""
HOST_ADDRESS = 0xFF
"""Address the host (PC) uses as 'address from' (open implementation; S1)."""
BROADCAST_ADDRESS = 0x00
"""Address 0: every amplifier on the line listens (used for restart before the SW ID is
known; each amplifier has its own USB/RS485 converter, seed 4.7.1)."""
SOSM_FRAME_BYTES = 5
"""SOSM frame length before stuffing: A (2), B (2), counter (1) (seed 4.7.1)."""
STOP_SEQUENCE = bytes([STX, STX, STX])
"""Host bytes that end SOSM (PROTOCOLS.md, *unverified*)."""
MAX_PARAMETERS = 255


class LorenzCommand(IntEnum):
    """Telegram command bytes (PROTOCOLS.md; seed 4.7)."""

    ACK = 0x06
    NACK = 0x15
    HELLO = 0x40
    READ_RAW = 0x41
    READ_CONFIG = 0x44
    WRITE_CONFIG = 0x46
    RESTART = 0x49
    GOTO_SPECIAL_MODE = 0x5A


class LorenzError(IntEnum):
    """NACK parameter: why a telegram was refused (open implementation's codes, S1)."""

    BAD_PARAMETER_SIZE = 40
    BAD_COMMAND = 41
    BAD_CHECKSUM = 42
    BAD_PARAMETER = 43
    BAD_ADDRESS = 44


class SosmChannels(Enum):
    """Which channels an SOSM frame carries; the seed streams both (seed 4.7.2)."""

    A = "A"
    B = "B"
    BOTH = "C"


class SosmRate(IntEnum):
    """SOSM sample rates in samples/s; the rate code sent is 5000 / rate (open impl., S1)."""

    S_250 = 250
    S_500 = 500
    S_1000 = 1000
    S_1250 = 1250
    S_2500 = 2500

    @property
    def code(self) -> int:
        return 5000 // int(self)


SOSM_MODE = 3
"""Special-mode number of SOSM (open implementation, S1)."""


def checksums(payload: bytes | Iterable[int]) -> tuple[int, int]:
    """(checksum, weighted checksum) of a telegram payload (command .. last parameter).

    checksum  s_k = (s_{k-1} + b_k) mod 256;
    weighted  w_k = w_{k-1} + s_k, a carry out of bit 7 added back (end-around carry).
    Seed 4.7.1 ("a sum of all bytes" and "a sum of sums"); S1 for the carry.
    """
    s = 0
    w = 0
    for b in payload:
        s = (s + b) & 0xFF
        w += s
        if w > 0xFF:
            w = (w + 1) & 0xFF
    return s, w


def stuff(data: bytes) -> bytes:
    """Double every 0x02 (seed 4.7.1)."""
    return data.replace(b"\x02", b"\x02\x02")


def unstuff(data: bytes) -> bytes:
    """Undo :func:`stuff`; a lone 0x02 (not doubled) raises :class:`ProtocolError`."""
    out = bytearray()
    i = 0
    n = len(data)
    while i < n:
        b = data[i]
        if b == STX:
            if i + 1 >= n or data[i + 1] != STX:
                raise ProtocolError("lone 0x02 in stuffed data", data, offset=i)
            i += 1
        out.append(b)
        i += 1
    return bytes(out)


@dataclass(frozen=True)
class Telegram:
    """One normal-Lorenz-mode telegram (seed Fig. 4.10)."""

    command: int
    address_to: int
    address_from: int
    parameters: bytes = b""

    def __post_init__(self) -> None:
        for name in ("command", "address_to", "address_from"):
            value = getattr(self, name)
            if not 0 <= value <= 0xFF:
                raise ValueError(f"Telegram.{name} = {value} is not a byte")
        if self.command == STX:
            raise ValueError("Telegram.command 0x02 is the STX byte; no such command")
        if len(self.parameters) > MAX_PARAMETERS:
            raise ValueError(f"Telegram carries {len(self.parameters)} parameters; at most "
                             f"{MAX_PARAMETERS} fit the count byte")
        object.__setattr__(self, "parameters", bytes(self.parameters))

    @property
    def payload(self) -> bytes:
        """command, address to, address from, count, parameters (what the sums cover)."""
        return bytes([self.command, self.address_to, self.address_from,
                      len(self.parameters)]) + self.parameters

    @property
    def command_name(self) -> str:
        try:
            return LorenzCommand(self.command).name
        except ValueError:
            return f"0x{self.command:02X}"

    def encode(self) -> bytes:
        """STX + stuffed (payload + checksum + weighted checksum)."""
        payload = self.payload
        return bytes([STX]) + stuff(payload + bytes(checksums(payload)))

    @classmethod
    def decode(cls, data: bytes) -> Telegram:
        """Decode exactly one encoded telegram; :class:`ProtocolError` names the fault."""
        if len(data) < 1 or data[0] != STX:
            raise ProtocolError("telegram does not start with STX 0x02", data, offset=0)
        body = unstuff(bytes(data[1:]))
        if len(body) < 6:
            raise ProtocolError(f"telegram too short ({len(body)} bytes after STX, "
                                "at least 6)", data, offset=0)
        count = body[3]
        if len(body) != 4 + count + 2:
            raise ProtocolError(f"telegram length {len(body)} does not match its "
                                f"parameter count {count}", data, offset=0)
        payload = body[:4 + count]
        got = (body[-2], body[-1])
        want = checksums(payload)
        if got != want:
            raise ProtocolError(f"telegram checksums {got[0]:#04x}/{got[1]:#04x}, "
                                f"expected {want[0]:#04x}/{want[1]:#04x}", data, offset=0)
        if body[0] == STX:
            raise ProtocolError("telegram command 0x02", data, offset=0)
        return cls(body[0], body[1], body[2], bytes(body[4:4 + count]))


def sosm_start_parameters(rate: SosmRate = SosmRate.S_1250, count: int = 0,
                          channels: SosmChannels = SosmChannels.BOTH) -> bytes:
    """Parameters of GOTO_SPECIAL_MODE for SOSM: mode 3, rate code, frame count (U16,
    0 = endless), channel letter.  Seed 4.7.2: 1250 S/s, infinite, channels A and B."""
    if not 0 <= count <= 0xFFFF:
        raise ValueError(f"SOSM frame count {count} outside 0..65535")
    return bytes([SOSM_MODE, SosmRate(rate).code]) + struct.pack(">H", count) + \
        channels.value.encode("ascii")


def parse_sosm_start_parameters(parameters: bytes) -> tuple[SosmRate, int, SosmChannels]:
    """Inverse of :func:`sosm_start_parameters`; :class:`ProtocolError` if malformed."""
    if len(parameters) != 5 or parameters[0] != SOSM_MODE:
        raise ProtocolError("not an SOSM start (mode 3, rate, count U16, channel)", parameters)
    rates = {r.code: r for r in SosmRate}
    if parameters[1] not in rates:
        raise ProtocolError(f"unknown SOSM rate code {parameters[1]}", parameters, offset=1)
    try:
        channels = SosmChannels(chr(parameters[4]))
    except ValueError:
        raise ProtocolError(f"unknown SOSM channel {parameters[4]:#04x}", parameters,
                            offset=4) from None
    return rates[parameters[1]], struct.unpack(">H", parameters[2:4])[0], channels


def encode_sosm_frame(channel_a: int, channel_b: int, counter: int) -> bytes:
    """One stuffed SOSM frame: A, B (big-endian I16, S1), counter (U8) (seed 4.7.1)."""
    return stuff(struct.pack(">hhB", channel_a, channel_b, counter & 0xFF))


def decode_sosm_frame(data: bytes) -> tuple[int, int, int]:
    """(channel A, channel B, counter) of one *unstuffed* 5-byte frame."""
    if len(data) != SOSM_FRAME_BYTES:
        raise ProtocolError(f"SOSM frame has {len(data)} bytes, expected 5", data)
    return struct.unpack(">hhB", data)


# ----------------------------------------------------------------------------- stream parser


@dataclass(frozen=True)
class SosmFrame:
    """One SOSM frame: channel A = shear bridge, B = bending bridge (seed 4.7.1), in
    amplifier counts (signed 16-bit); ``offset`` is its first byte in the raw stream."""

    counter: int
    channel_a: int
    channel_b: int
    offset: int


class StreamIssueKind(Enum):
    """Everything the parser drops, each reported once with its raw offset."""

    GARBAGE = "garbage"                  # bytes not part of any frame or telegram
    SYNC_LOST = "sync_lost"              # counter differed from the expected one
    COUNTER_GAP = "counter_gap"          # frames missing between two synced frames
    BUFFER_FLUSHED = "buffer_flushed"    # input overgrew the backlog limit (seed 4.7.2)
    BAD_TELEGRAM = "bad_telegram"        # checksum or structure of a telegram wrong
    TRUNCATED = "truncated"              # stream ended inside a frame or telegram


@dataclass(frozen=True)
class StreamIssue:
    kind: StreamIssueKind
    offset: int
    length: int
    message: str


@dataclass(frozen=True)
class SyncAcquired:
    """Three consecutive counters seen (seed 4.7.2); ``offset`` of the first used frame."""

    offset: int
    counter: int


@dataclass(frozen=True)
class ReceivedTelegram:
    """A telegram with a valid checksum found in the stream at raw ``offset``."""

    telegram: Telegram
    offset: int


StreamEvent = SosmFrame | ReceivedTelegram | StreamIssue | SyncAcquired


class LorenzStreamParser:
    """Incremental parser of the amplifier -> host byte stream (telegrams and SOSM).

    ``feed(data)`` returns the events the new bytes complete, in stream order.  Telegrams
    come out as :class:`ReceivedTelegram`; every offset is in the raw (stuffed) stream;
    lengths of issues count unstuffed bytes.

    SOSM synchronisation (seed 4.7.2): out of sync, the parser looks for three counter
    bytes five bytes apart that count up by one; from there every frame whose counter is
    the expected one is emitted; a wrong counter loses sync and the search starts again
    (frames skipped across a re-sync are reported as ``COUNTER_GAP``).  If more than
    ``max_backlog_bytes`` arrive at once (the reader fell behind), all but the newest
    ``max_backlog_bytes // 2`` bytes are flushed and sync is searched again: only the
    newest data matters to a 250 Hz controller.  ``max_backlog_bytes=None`` never flushes
    (used to decode captures).  ``sosm=False`` parses telegrams only (device side).
    """

    _DATA = 0
    _STX = 1
    AMBIGUITY_WINDOW_BYTES = 60
    """Longest wait (unstuffed bytes, 12 frames) to tell the counter from a counting
    data byte before taking the earliest alignment."""
    MIN_TRUSTED_RUN = 8
    """Frames a sync must last before a later re-sync reports the counter gap: a sync
    that dies sooner may have been on a data byte, its counters are not trusted."""

    def __init__(self, *, sosm: bool = True, max_backlog_bytes: int | None = 4096):
        if max_backlog_bytes is not None and max_backlog_bytes < 64:
            raise ValueError("max_backlog_bytes must be at least 64")
        self.sosm = sosm
        self.max_backlog_bytes = max_backlog_bytes
        self._offset = 0              # raw offset of the next byte fed
        self._pending_stx: int | None = None  # raw offset of an undecided 0x02
        self._tokens: list[tuple[int, int, int]] = []  # (kind, value, raw offset)
        self._synced = False
        self._expected: int = 0
        self._last_counter: int | None = None
        self._run_frames = 0
        self._ambiguous_from = 0
        self._garbage_start: int | None = None
        self._garbage_len = 0
        self.garbage_bytes_total = 0
        """Bytes dropped as garbage so far (the events report them in runs)."""

    @property
    def in_sync(self) -> bool:
        return self._synced

    @property
    def bytes_fed(self) -> int:
        return self._offset

    def reset_sync(self) -> None:
        """Forget synchronisation (e.g. after the host restarted the stream)."""
        self._synced = False
        self._last_counter = None

    # -- byte layer: undo the stuffing ------------------------------------------------
    def feed(self, data: bytes) -> list[StreamEvent]:
        events: list[StreamEvent] = []
        data = bytes(data)
        if self.max_backlog_bytes is not None and \
                len(data) + len(self._tokens) > self.max_backlog_bytes:
            keep = self.max_backlog_bytes // 2
            drop_from_data = max(0, len(data) - keep)
            dropped = len(self._tokens) + drop_from_data + (self._pending_stx is not None)
            start = self._tokens[0][2] if self._tokens else (
                self._pending_stx if self._pending_stx is not None else self._offset)
            self._flush_garbage(events)
            events.append(StreamIssue(StreamIssueKind.BUFFER_FLUSHED, start, dropped,
                                      f"reader fell behind: flushed {dropped} bytes, "
                                      "searching sync again"))
            self._tokens.clear()
            self._pending_stx = None
            self._offset += drop_from_data
            data = data[drop_from_data:]
            self.reset_sync()
        tokens = self._tokens
        off = self._offset
        pending = self._pending_stx
        for b in data:
            if pending is not None:
                if b == STX:
                    tokens.append((self._DATA, STX, pending))
                    pending = None
                    off += 1
                    continue
                tokens.append((self._STX, STX, pending))
                pending = None
            if b == STX:
                pending = off
            else:
                tokens.append((self._DATA, b, off))
            off += 1
        self._offset = off
        self._pending_stx = pending
        self._scan(events, final=False)
        return events

    def finish(self) -> list[StreamEvent]:
        """End of stream: report what is left (a partial frame or telegram)."""
        events: list[StreamEvent] = []
        if self._pending_stx is not None:
            self._tokens.append((self._STX, STX, self._pending_stx))
            self._pending_stx = None
        self._scan(events, final=True)
        if self._tokens:
            first = self._tokens[0][2]
            if self._synced:
                self._flush_garbage(events)
                events.append(StreamIssue(StreamIssueKind.TRUNCATED, first,
                                          self._offset - first,
                                          f"stream ended inside a frame "
                                          f"({len(self._tokens)} of 5 bytes)"))
            else:
                for t in self._tokens:
                    self._garbage(t[2])
            self._tokens.clear()
        self._flush_garbage(events)
        return events

    # -- token layer ---------------------------------------------------------------------
    def _garbage(self, offset: int, length: int = 1) -> None:
        if self._garbage_start is None:
            self._garbage_start = offset
            self._garbage_len = 0
        self._garbage_len += length
        self.garbage_bytes_total += length

    def _flush_garbage(self, events: list[StreamEvent]) -> None:
        if self._garbage_start is not None:
            events.append(StreamIssue(StreamIssueKind.GARBAGE, self._garbage_start,
                                      self._garbage_len,
                                      f"{self._garbage_len} bytes not part of any frame"))
            self._garbage_start = None
            self._garbage_len = 0

    def _scan(self, events: list[StreamEvent], final: bool) -> None:
        tokens = self._tokens
        i = 0
        n = len(tokens)
        while i < n:
            if tokens[i][0] == self._STX:
                used = self._try_telegram(i, events, final)
                if used == 0:   # incomplete telegram: wait for more bytes
                    break
                i += used
                continue
            j = i
            while j < n and tokens[j][0] == self._DATA:
                j += 1
            i += self._consume_data(i, j, events, final or j < n)
            if j == n:
                break           # the tail (< 15 bytes) waits for more bytes or finish()
            # an STX follows: the tail cannot become a frame
            if i < j:
                self._synced_lost_by_stx(events, tokens[i][2])
            for t in tokens[i:j]:
                self._garbage(t[2])
            i = j
        del tokens[:i]

    def _synced_lost_by_stx(self, events: list[StreamEvent], offset: int) -> None:
        if self._synced:
            self._synced = False
            if self._run_frames < self.MIN_TRUSTED_RUN:
                self._last_counter = None
            events.append(StreamIssue(StreamIssueKind.SYNC_LOST, offset, 0,
                                      "SOSM stream interrupted by a telegram start (lone "
                                      "0x02)"))

    def _try_telegram(self, i: int, events: list[StreamEvent], final: bool) -> int:
        """Parse a telegram at token i (an STX).  Returns tokens used (0 = need more)."""
        tokens = self._tokens
        n = len(tokens)
        start = tokens[i][2]
        body: list[int] = []
        k = i + 1
        need = 6
        while k < n and len(body) < need:
            kind, value, _ = tokens[k]
            if kind == self._STX:
                break   # a new telegram starts: this one is truncated
            body.append(value)
            if len(body) == 4:
                need = 4 + value + 2
            k += 1
        if len(body) < need and k >= n and not final:
            return 0
        if len(body) < need:
            # truncated by a new STX or end of stream: report the STX, rescan the rest
            self._flush_garbage(events)
            end = tokens[k - 1][2] + 1 if k > i + 1 else start + 1
            events.append(StreamIssue(StreamIssueKind.BAD_TELEGRAM, start, end - start,
                                      f"telegram truncated after {len(body)} of {need} "
                                      "bytes"))
            self._synced_lost_by_stx(events, start)
            return 1
        payload = bytes(body[:-2])
        want = checksums(payload)
        if (body[-2], body[-1]) != want or body[0] == STX:
            self._flush_garbage(events)
            events.append(StreamIssue(
                StreamIssueKind.BAD_TELEGRAM, start, 1,
                f"telegram checksums {body[-2]:#04x}/{body[-1]:#04x}, expected "
                f"{want[0]:#04x}/{want[1]:#04x}; resuming after its STX"))
            self._synced_lost_by_stx(events, start)
            return 1   # drop only the STX; the bytes after it are parsed again
        self._flush_garbage(events)
        self._synced_lost_by_stx(events, start)
        events.append(ReceivedTelegram(Telegram(payload[0], payload[1], payload[2],
                                                payload[4:]), start))
        return k - i

    def _counts_up(self, q: int, j: int) -> tuple[int, bool]:
        """Frames that count up from the counter candidate at token q (within tokens[:j])
        and whether the run breaks before j."""
        tokens = self._tokens
        c = tokens[q][1]
        k = 1
        while q + 5 * k < j:
            if tokens[q + 5 * k][1] != (c + k) & 0xFF:
                return k, True
            k += 1
        return k, False

    def _find_sync(self, p: int, j: int, final: bool) -> int:
        """Token index of the first counter of a sync (seed 4.7.2: three consecutive
        counters), -1 if none, -2 if undecided.

        A data byte that happens to count up by one per frame (a slowly ramping signal's
        low byte) also passes the three-counter test; when two alignments pass, the one
        whose run breaks first within the bytes at hand is data, and with no break yet
        the parser waits for more bytes (up to :attr:`AMBIGUITY_WINDOW_BYTES`, then it
        takes the earliest).  Deviation S1 (the seed uses the first match)."""
        tokens = self._tokens
        q = p
        while q + 10 < j:
            c = tokens[q][1]
            if tokens[q + 5][1] == (c + 1) & 0xFF and tokens[q + 10][1] == (c + 2) & 0xFF:
                break
            q += 1
        else:
            return -1
        runs = {}
        for d in range(5):
            r = q + d
            if r + 10 < j:
                length, broken = self._counts_up(r, j)
                if length >= 3:
                    runs[r] = (length, broken)
        if len(runs) == 1:
            return q
        alive = [r for r, (_, broken) in runs.items() if not broken]
        if len(alive) == 1:
            return alive[0]
        if not alive:
            return max(runs, key=lambda r: runs[r][0])
        if final or j - q >= self.AMBIGUITY_WINDOW_BYTES:
            return alive[0]
        self._ambiguous_from = q
        return -2

    def _consume_data(self, i: int, j: int, events: list[StreamEvent],
                      final: bool = False) -> int:
        """Consume SOSM data tokens[i:j]; returns how many were used (the rest wait)."""
        tokens = self._tokens
        if not self.sosm:
            for t in tokens[i:j]:
                self._garbage(t[2])
            return j - i
        p = i
        while True:
            if self._synced:
                if j - p < SOSM_FRAME_BYTES:
                    break
                counter = tokens[p + 4][1]
                if counter == self._expected:
                    self._emit_frame(p, events)
                    p += SOSM_FRAME_BYTES
                    continue
                self._synced = False
                events.append(StreamIssue(
                    StreamIssueKind.SYNC_LOST, tokens[p + 4][2], 1,
                    f"counter {counter}, expected {self._expected}"))
                if self._run_frames < self.MIN_TRUSTED_RUN:
                    self._last_counter = None
                continue
            # out of sync: look for counters c, c+1, c+2 at q, q+5, q+10
            found = self._find_sync(p, j, final)
            if found == -2:     # two alignments fit: wait for more bytes to decide
                keep_from = max(p, self._ambiguous_from - 4)
                for t in tokens[p:keep_from]:
                    self._garbage(t[2])
                p = keep_from
                break
            if found < 0:
                keep_from = max(p, j - 14)  # the last 14 bytes may still start a sync
                for t in tokens[p:keep_from]:
                    self._garbage(t[2])
                p = keep_from
                break
            first = found - 4 if found - 4 >= p else found + 1  # whole frame before c?
            for t in tokens[p:first]:
                self._garbage(t[2])
            self._flush_garbage(events)
            counter = tokens[first + 4][1]
            self._synced = True
            self._expected = counter
            self._run_frames = 0
            events.append(SyncAcquired(tokens[first][2], counter))
            if self._last_counter is not None:
                missing = (counter - self._last_counter - 1) & 0xFF
                if missing:
                    events.append(StreamIssue(
                        StreamIssueKind.COUNTER_GAP, tokens[first][2], missing,
                        f"{missing} frames missing (counter {self._last_counter} -> "
                        f"{counter}, modulo 256)"))
            p = first
        return p - i

    def _emit_frame(self, p: int, events: list[StreamEvent]) -> None:
        tokens = self._tokens
        a = (tokens[p][1] << 8) | tokens[p + 1][1]
        b = (tokens[p + 2][1] << 8) | tokens[p + 3][1]
        counter = tokens[p + 4][1]
        if a >= 0x8000:
            a -= 0x10000
        if b >= 0x8000:
            b -= 0x10000
        events.append(SosmFrame(counter, a, b, tokens[p][2]))
        self._last_counter = counter
        self._expected = (counter + 1) & 0xFF
        self._run_frames += 1
