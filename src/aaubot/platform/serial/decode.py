"""Decode captured serial byte streams into JSON lines (one object per frame or fault).

``decode_fts(stream_in, out)``: a capture of the amplifier -> host direction of one Lorenz
amplifier (telegrams and SOSM frames).  ``decode_imu(stream_in, out)``: a capture of an
Xsens MTi's output.  Every line is a JSON object with a ``type``:

* ``sosm_frame`` (offset, counter, shear_counts = channel A, bending_counts = channel B),
  ``telegram`` (offset, command, address_to, address_from, parameters as hex),
  ``sync`` (offset, counter) for the FTS;
* ``mtdata2`` (offset and the decoded fields), ``message`` (offset, mid, data hex) for
  the IMU;
* ``error`` (kind, offset, length, message) for every byte run that is not usable;
* a final ``summary``.

Offsets are byte positions in the capture.  The return value is the exit code: 0 when
the capture held usable data (every error was recoverable), 2 when it held none or could
not be read.  Nothing here raises on bad input.
"""

from __future__ import annotations

import json
from typing import BinaryIO, TextIO

from aaubot.platform.serial.lorenz import (
    LorenzStreamParser,
    ReceivedTelegram,
    SosmFrame,
    StreamIssue,
    StreamIssueKind,
    SyncAcquired,
)
from aaubot.platform.serial.xsens import ReceivedMessage, XbusIssue, XbusParser

__all__ = ["decode_fts", "decode_imu", "EXIT_OK", "EXIT_UNUSABLE"]

EXIT_OK = 0
EXIT_UNUSABLE = 2
_CHUNK = 65536


def _emit(out: TextIO, obj: dict) -> None:
    out.write(json.dumps(obj, allow_nan=False, separators=(",", ":")) + "\n")


class _Reader:
    """Iterate the capture in chunks; a read error becomes an ``error`` line and sets
    :attr:`failed` (the data before it is still decoded)."""

    def __init__(self, stream_in: BinaryIO, out: TextIO):
        self.stream_in = stream_in
        self.out = out
        self.failed = False

    def __iter__(self):
        while True:
            try:
                chunk = self.stream_in.read(_CHUNK)
            except (OSError, ValueError) as exc:
                self._fail(f"cannot read the capture: {exc}")
                return
            if not chunk:
                return
            if not isinstance(chunk, bytes | bytearray):
                self._fail("the capture must be opened in binary mode")
                return
            yield bytes(chunk)

    def _fail(self, message: str) -> None:
        self.failed = True
        _emit(self.out, {"type": "error", "kind": "read_error", "offset": None, "length": 0,
                         "message": message})


def decode_fts(stream_in: BinaryIO, out: TextIO) -> int:
    """Lorenz amplifier capture -> JSON lines; exit code 0 or 2 (module docstring)."""
    parser = LorenzStreamParser(max_backlog_bytes=None)
    counts = {"frames": 0, "telegrams": 0, "errors": 0, "lost_frames": 0}

    def handle(events) -> None:
        for e in events:
            if isinstance(e, SosmFrame):
                counts["frames"] += 1
                _emit(out, {"type": "sosm_frame", "offset": e.offset, "counter": e.counter,
                            "shear_counts": e.channel_a, "bending_counts": e.channel_b})
            elif isinstance(e, ReceivedTelegram):
                counts["telegrams"] += 1
                t = e.telegram
                _emit(out, {"type": "telegram", "offset": e.offset, "command": t.command_name,
                            "address_to": t.address_to, "address_from": t.address_from,
                            "parameters": t.parameters.hex()})
            elif isinstance(e, SyncAcquired):
                _emit(out, {"type": "sync", "offset": e.offset, "counter": e.counter})
            elif isinstance(e, StreamIssue):
                counts["errors"] += 1
                if e.kind is StreamIssueKind.COUNTER_GAP:
                    counts["lost_frames"] += e.length
                _emit(out, {"type": "error", "kind": e.kind.value, "offset": e.offset,
                            "length": e.length, "message": e.message})

    reader = _Reader(stream_in, out)
    for chunk in reader:
        handle(parser.feed(chunk))
    handle(parser.finish())
    usable = (counts["frames"] > 0 or counts["telegrams"] > 0) and not reader.failed
    _emit(out, {"type": "summary", "bytes": parser.bytes_fed, **counts, "usable": usable})
    return EXIT_OK if usable else EXIT_UNUSABLE


def decode_imu(stream_in: BinaryIO, out: TextIO) -> int:
    """Xsens MTi capture -> JSON lines; exit code 0 or 2 (module docstring)."""
    parser = XbusParser()
    counts = {"packets": 0, "messages": 0, "errors": 0, "lost_packets": 0}
    last_counter: list[int | None] = [None]
    fed = [0]

    def handle(events) -> None:
        for e in events:
            if isinstance(e, ReceivedMessage):
                if e.mtdata2 is not None:
                    counts["packets"] += 1
                    pc = e.mtdata2.packet_counter
                    if pc is not None:
                        if last_counter[0] is not None:
                            counts["lost_packets"] += (pc - last_counter[0] - 1) & 0xFFFF
                        last_counter[0] = pc
                    _emit(out, {"type": "mtdata2", "offset": e.offset, **e.mtdata2.to_json()})
                else:
                    counts["messages"] += 1
                    _emit(out, {"type": "message", "offset": e.offset,
                                "mid": e.message.mid_name, "data": e.message.data.hex()})
            elif isinstance(e, XbusIssue):
                counts["errors"] += 1
                _emit(out, {"type": "error", "kind": e.kind.value, "offset": e.offset,
                            "length": e.length, "message": e.message})

    reader = _Reader(stream_in, out)
    for chunk in reader:
        fed[0] += len(chunk)
        handle(parser.feed(chunk))
    handle(parser.finish())
    usable = (counts["packets"] > 0 or counts["messages"] > 0) and not reader.failed
    _emit(out, {"type": "summary", "bytes": fed[0], **counts, "usable": usable})
    return EXIT_OK if usable else EXIT_UNUSABLE
