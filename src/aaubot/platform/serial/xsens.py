"""Xsens MTi "Xbus" messages and MTData2 packets (seed 3.8; PROTOCOLS.md).

Message::

    0xFA | bus id 0xFF | message id | length | [extended length U16 if length == 0xFF] |
    data | checksum

valid when the low byte of the sum of every byte after the preamble, checksum included,
is zero.  Multi-byte fields are big-endian.  MTData2 (message id 0x36) is a list of
``(data id U16, size U8, payload)`` items; the two low bits of a data id select the
number format (0 float32, 3 float64; the fixed-point formats 1 and 2 are reported as
unsupported), bits 2-3 the coordinate frame (ENU, NED, NWU).

The seed's 2008 MTi spoke the legacy MTData (0x32) message; we implement MTData2, the
current devices' format (deviation S5).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from dataclasses import dataclass, field
from enum import Enum, IntEnum

import numpy as np

from aaubot.errors import ProtocolError
from aaubot.robotio.interface import ImuSample

__all__ = [
    "PREAMBLE", "BUS_ID", "MAX_DATA_BYTES", "XsensMid", "DataId", "XsensErrorCode",
    "XbusMessage", "encode_message", "decode_message", "message_checksum",
    "OutputSetting", "encode_output_configuration", "decode_output_configuration",
    "MtData2", "decode_mtdata2", "encode_mtdata2", "XbusParser", "XbusIssueKind",
    "XbusIssue", "ReceivedMessage", "IMU_SAMPLE_RATE_HZ", "SAMPLE_TIME_FINE_HZ",
]

PREAMBLE = 0xFA
BUS_ID = 0xFF
"""Master device bus identifier (the MTi itself)."""
MAX_DATA_BYTES = 2048
"""Largest data field accepted (extended length); longer headers are treated as garbage."""
IMU_SAMPLE_RATE_HZ = 200
"""The seed's MTi rate (seed 3.8: 200 samples/s, below the 250 Hz control rate)."""
SAMPLE_TIME_FINE_HZ = 10_000
"""Ticks per second of the sample-time-fine counter (0x1060)."""


class XsensMid(IntEnum):
    """Message identifiers; a reply carries id + 1."""

    WAKE_UP = 0x3E
    WAKE_UP_ACK = 0x3F
    GOTO_CONFIG = 0x30
    GOTO_CONFIG_ACK = 0x31
    GOTO_MEASUREMENT = 0x10
    GOTO_MEASUREMENT_ACK = 0x11
    RESET = 0x40
    RESET_ACK = 0x41
    ERROR = 0x42
    MTDATA = 0x32
    MTDATA2 = 0x36
    SET_OUTPUT_CONFIGURATION = 0xC0
    SET_OUTPUT_CONFIGURATION_ACK = 0xC1


class XsensErrorCode(IntEnum):
    """Payload of an ERROR message (1 byte)."""

    INVALID_PERIOD = 0x03
    INVALID_MESSAGE = 0x04
    TIMER_OVERFLOW = 0x1E
    BAUD_RATE = 0x20
    INVALID_PARAMETER = 0x21


class DataId(IntEnum):
    """MTData2 data identifiers used here (float32, ENU variants)."""

    PACKET_COUNTER = 0x1020
    SAMPLE_TIME_FINE = 0x1060
    QUATERNION = 0x2010
    EULER_ANGLES = 0x2030
    ACCELERATION = 0x4020
    RATE_OF_TURN = 0x8020
    MAGNETIC_FIELD = 0xC020


_FORMAT_MASK = 0x0003
_VECTOR_IDS = {DataId.QUATERNION & 0xFFF0: 4,
               DataId.EULER_ANGLES & 0xFFF0: 3,
               DataId.ACCELERATION & 0xFFF0: 3,
               DataId.RATE_OF_TURN & 0xFFF0: 3,
               DataId.MAGNETIC_FIELD & 0xFFF0: 3}
"""Vector items by data id with the format and frame bits cleared: number of values."""


def message_checksum(body: bytes) -> int:
    """Checksum byte for ``body`` = bus id .. last data byte: (-sum) mod 256."""
    return (-sum(body)) & 0xFF


@dataclass(frozen=True)
class XbusMessage:
    """One Xbus message: id and data (bus id is always the master's 0xFF here)."""

    mid: int
    data: bytes = b""
    bus_id: int = BUS_ID

    def __post_init__(self) -> None:
        if not 0 <= self.mid <= 0xFF or not 0 <= self.bus_id <= 0xFF:
            raise ValueError(f"XbusMessage mid {self.mid} / bus id {self.bus_id} not a byte")
        if len(self.data) > MAX_DATA_BYTES:
            raise ValueError(f"XbusMessage data of {len(self.data)} bytes exceeds "
                             f"{MAX_DATA_BYTES}")
        object.__setattr__(self, "data", bytes(self.data))

    @property
    def mid_name(self) -> str:
        try:
            return XsensMid(self.mid).name
        except ValueError:
            return f"0x{self.mid:02X}"

    def encode(self) -> bytes:
        return encode_message(self.mid, self.data, self.bus_id)


def encode_message(mid: int, data: bytes = b"", bus_id: int = BUS_ID) -> bytes:
    """Preamble, bus id, mid, length (0xFF + U16 when >= 255 bytes), data, checksum."""
    n = len(data)
    if n > MAX_DATA_BYTES:
        raise ValueError(f"Xbus data of {n} bytes exceeds {MAX_DATA_BYTES}")
    if n < 0xFF:
        body = bytes([bus_id, mid, n]) + bytes(data)
    else:
        body = bytes([bus_id, mid, 0xFF]) + struct.pack(">H", n) + bytes(data)
    return bytes([PREAMBLE]) + body + bytes([message_checksum(body)])


def decode_message(frame: bytes) -> XbusMessage:
    """Decode exactly one message; :class:`ProtocolError` names what is wrong."""
    if len(frame) < 5:
        raise ProtocolError(f"Xbus message too short ({len(frame)} bytes, at least 5)", frame)
    if frame[0] != PREAMBLE:
        raise ProtocolError("Xbus message does not start with preamble 0xFA", frame, 0)
    n = frame[3]
    header = 4
    if n == 0xFF:
        if len(frame) < 7:
            raise ProtocolError("Xbus extended length truncated", frame, 3)
        n = struct.unpack(">H", frame[4:6])[0]
        header = 6
        if n > MAX_DATA_BYTES:
            raise ProtocolError(f"Xbus extended length {n} exceeds {MAX_DATA_BYTES}", frame, 4)
    if len(frame) != header + n + 1:
        raise ProtocolError(f"Xbus message of {len(frame)} bytes, its length field says "
                            f"{header + n + 1}", frame, 3)
    if sum(frame[1:]) & 0xFF:
        raise ProtocolError("Xbus checksum wrong", frame, len(frame) - 1)
    return XbusMessage(frame[2], frame[header:header + n], frame[1])


# ----------------------------------------------------------------------- output configuration


@dataclass(frozen=True)
class OutputSetting:
    """One SetOutputConfiguration entry: data id and output rate in Hz (0xFFFF = with
    every packet, used for counters and time stamps)."""

    data_id: int
    rate_hz: int

    def __post_init__(self) -> None:
        if not 0 <= self.data_id <= 0xFFFF or not 0 <= self.rate_hz <= 0xFFFF:
            raise ValueError(f"OutputSetting {self.data_id:#x} @ {self.rate_hz} Hz "
                             "is not two U16")


EVERY_PACKET = 0xFFFF


def encode_output_configuration(settings: Iterable[OutputSetting]) -> bytes:
    """Data of SetOutputConfiguration (0xC0): (data id U16, rate U16) pairs."""
    return b"".join(struct.pack(">HH", s.data_id, s.rate_hz) for s in settings)


def decode_output_configuration(data: bytes) -> tuple[OutputSetting, ...]:
    if len(data) % 4:
        raise ProtocolError(f"output configuration of {len(data)} bytes is not a "
                            "multiple of 4", data)
    return tuple(OutputSetting(*struct.unpack(">HH", data[k:k + 4]))
                 for k in range(0, len(data), 4))


def default_output_configuration(rate_hz: int = IMU_SAMPLE_RATE_HZ) -> tuple[OutputSetting, ...]:
    """Quaternion, rate of turn, acceleration at ``rate_hz``; counter and fine time with
    every packet (seed 3.8: 200 Hz)."""
    return (OutputSetting(DataId.PACKET_COUNTER, EVERY_PACKET),
            OutputSetting(DataId.SAMPLE_TIME_FINE, EVERY_PACKET),
            OutputSetting(DataId.QUATERNION, rate_hz),
            OutputSetting(DataId.RATE_OF_TURN, rate_hz),
            OutputSetting(DataId.ACCELERATION, rate_hz))


# ------------------------------------------------------------------------------------ MTData2


@dataclass(frozen=True)
class MtData2:
    """The fields of one MTData2 packet this project uses; absent fields are None.

    ``quaternion_wxyz`` orientation of the sensor in the (ENU) world frame;
    ``rate_of_turn_rad_s`` and ``acceleration_m_s2`` (specific force, includes gravity)
    in the sensor frame; ``sample_time_fine`` in 1/10000 s ticks.  ``unknown_ids`` lists
    items skipped because this parser does not know or support them.
    """

    packet_counter: int | None = None
    sample_time_fine: int | None = None
    quaternion_wxyz: tuple[float, float, float, float] | None = None
    rate_of_turn_rad_s: tuple[float, float, float] | None = None
    acceleration_m_s2: tuple[float, float, float] | None = None
    euler_deg: tuple[float, float, float] | None = None
    magnetic_field: tuple[float, float, float] | None = None
    unknown_ids: tuple[int, ...] = field(default=())

    def as_imu_sample(self) -> ImuSample:
        """The robot-I/O view (NaN for missing fields)."""
        nan3 = (math.nan,) * 3
        return ImuSample(np.array(self.quaternion_wxyz or (math.nan,) * 4),
                         np.array(self.rate_of_turn_rad_s or nan3),
                         np.array(self.acceleration_m_s2 or nan3))

    def to_json(self) -> dict:
        out: dict = {}
        for name in ("packet_counter", "sample_time_fine", "quaternion_wxyz",
                     "rate_of_turn_rad_s", "acceleration_m_s2", "euler_deg", "magnetic_field"):
            value = getattr(self, name)
            if value is not None:
                if isinstance(value, tuple):
                    value = [v if math.isfinite(v) else None for v in value]
                out[name] = value
        if self.unknown_ids:
            out["unknown_ids"] = [f"0x{i:04X}" for i in self.unknown_ids]
        return out


_FIELD_BY_GROUP = {
    DataId.QUATERNION & 0xFFF0: "quaternion_wxyz",
    DataId.EULER_ANGLES & 0xFFF0: "euler_deg",
    DataId.ACCELERATION & 0xFFF0: "acceleration_m_s2",
    DataId.RATE_OF_TURN & 0xFFF0: "rate_of_turn_rad_s",
    DataId.MAGNETIC_FIELD & 0xFFF0: "magnetic_field",
}


def decode_mtdata2(data: bytes) -> MtData2:
    """Parse MTData2 items; :class:`ProtocolError` on an item that overruns the packet or
    has the wrong size for its id."""
    values: dict = {}
    unknown: list[int] = []
    k = 0
    n = len(data)
    while k < n:
        if k + 3 > n:
            raise ProtocolError(f"MTData2 item header truncated ({n - k} bytes left)", data, k)
        data_id, size = struct.unpack(">HB", data[k:k + 3])
        start = k + 3
        end = start + size
        if end > n:
            raise ProtocolError(f"MTData2 item 0x{data_id:04X} of {size} bytes overruns the "
                                f"packet ({n - start} left)", data, k)
        payload = data[start:end]
        group = data_id & 0xFFF0
        fmt = data_id & _FORMAT_MASK
        if data_id == DataId.PACKET_COUNTER:
            if size != 2:
                raise ProtocolError(f"packet counter of {size} bytes, expected 2", data, k)
            values["packet_counter"] = struct.unpack(">H", payload)[0]
        elif data_id == DataId.SAMPLE_TIME_FINE:
            if size != 4:
                raise ProtocolError(f"sample time fine of {size} bytes, expected 4", data, k)
            values["sample_time_fine"] = struct.unpack(">I", payload)[0]
        elif group in _FIELD_BY_GROUP and fmt in (0, 3):
            count = _VECTOR_IDS[group]
            width = 4 if fmt == 0 else 8
            if size != count * width:
                raise ProtocolError(f"item 0x{data_id:04X} of {size} bytes, expected "
                                    f"{count * width}", data, k)
            values[_FIELD_BY_GROUP[group]] = struct.unpack(f">{count}{'f' if fmt == 0 else 'd'}",
                                                           payload)
        else:
            unknown.append(data_id)
        k = end
    return MtData2(unknown_ids=tuple(unknown), **values)


def encode_mtdata2(sample: MtData2) -> bytes:
    """MTData2 data field (float32 formats, ENU) for the fields that are set."""
    parts = []
    if sample.packet_counter is not None:
        parts.append(struct.pack(">HBH", DataId.PACKET_COUNTER, 2, sample.packet_counter & 0xFFFF))
    if sample.sample_time_fine is not None:
        parts.append(struct.pack(">HBI", DataId.SAMPLE_TIME_FINE, 4,
                                 sample.sample_time_fine & 0xFFFFFFFF))
    for data_id, name in ((DataId.QUATERNION, "quaternion_wxyz"),
                          (DataId.RATE_OF_TURN, "rate_of_turn_rad_s"),
                          (DataId.ACCELERATION, "acceleration_m_s2"),
                          (DataId.EULER_ANGLES, "euler_deg"),
                          (DataId.MAGNETIC_FIELD, "magnetic_field")):
        value = getattr(sample, name)
        if value is not None:
            parts.append(struct.pack(f">HB{len(value)}f", data_id, 4 * len(value), *value))
    return b"".join(parts)


# ----------------------------------------------------------------------------- stream parser


class XbusIssueKind(Enum):
    GARBAGE = "garbage"            # bytes before a preamble / not a message
    BAD_CHECKSUM = "bad_checksum"  # a complete message whose checksum fails
    BAD_LENGTH = "bad_length"      # extended length above MAX_DATA_BYTES
    BAD_PAYLOAD = "bad_payload"    # checksum fine, MTData2 items malformed
    TRUNCATED = "truncated"        # stream ended inside a message


@dataclass(frozen=True)
class XbusIssue:
    kind: XbusIssueKind
    offset: int
    length: int
    message: str


@dataclass(frozen=True)
class ReceivedMessage:
    """A message with a valid checksum at raw ``offset``; ``mtdata2`` is decoded for
    MTData2 messages (None otherwise)."""

    message: XbusMessage
    offset: int
    mtdata2: MtData2 | None = None


XbusEvent = ReceivedMessage | XbusIssue


class XbusParser:
    """Incremental parser of an Xbus byte stream; never raises on its input.

    Sync: a message starts at ``0xFA 0xFF``; after a bad checksum the search resumes at
    the byte after that preamble, so a false preamble costs one message at most.  A
    length above ``max_data_bytes`` marks a false preamble at once (a driver that knows
    its messages are short sets it low so that a false header does not stall it).
    """

    def __init__(self, *, max_data_bytes: int = MAX_DATA_BYTES) -> None:
        if not 0 < max_data_bytes <= MAX_DATA_BYTES:
            raise ValueError(f"max_data_bytes must be in 1..{MAX_DATA_BYTES}")
        self.max_data_bytes = max_data_bytes
        self._buf = bytearray()
        self._base = 0          # raw offset of _buf[0]
        self._garbage_start: int | None = None
        self._garbage_len = 0
        self.garbage_bytes_total = 0

    def _garbage(self, offset: int, length: int) -> None:
        if length <= 0:
            return
        if self._garbage_start is None:
            self._garbage_start = offset
            self._garbage_len = 0
        self._garbage_len += length
        self.garbage_bytes_total += length

    def _flush_garbage(self, events: list[XbusEvent]) -> None:
        if self._garbage_start is not None:
            events.append(XbusIssue(XbusIssueKind.GARBAGE, self._garbage_start,
                                    self._garbage_len,
                                    f"{self._garbage_len} bytes not part of any message"))
            self._garbage_start = None

    def feed(self, data: bytes) -> list[XbusEvent]:
        events: list[XbusEvent] = []
        buf = self._buf
        buf += data
        pos = 0
        while True:
            start = buf.find(b"\xfa\xff", pos)
            if start < 0:
                keep = len(buf) - 1 if buf and buf[-1] == PREAMBLE else len(buf)
                self._garbage(self._base + pos, keep - pos)
                pos = keep
                break
            self._garbage(self._base + pos, start - pos)
            pos = start
            if len(buf) - start < 5:
                break
            n = buf[start + 3]
            header = 4
            if n == 0xFF:
                if len(buf) - start < 7:
                    break
                n = (buf[start + 4] << 8) | buf[start + 5]
                header = 6
            if n > self.max_data_bytes:
                self._flush_garbage(events)
                events.append(XbusIssue(XbusIssueKind.BAD_LENGTH, self._base + start, 1,
                                        f"length {n} exceeds {self.max_data_bytes}"))
                self.garbage_bytes_total += 1
                pos = start + 1
                continue
            total = header + n + 1
            if len(buf) - start < total:
                break
            frame = bytes(buf[start:start + total])
            if sum(frame[1:]) & 0xFF:
                self._flush_garbage(events)
                events.append(XbusIssue(XbusIssueKind.BAD_CHECKSUM, self._base + start, total,
                                        f"checksum wrong in a message of {total} bytes "
                                        f"(mid 0x{frame[2]:02X}); resuming after its "
                                        "preamble"))
                self.garbage_bytes_total += 1
                pos = start + 1
                continue
            self._flush_garbage(events)
            message = XbusMessage(frame[2], frame[header:header + n], frame[1])
            if message.mid == XsensMid.MTDATA2:
                try:
                    events.append(ReceivedMessage(message, self._base + start,
                                                  decode_mtdata2(message.data)))
                except ProtocolError as exc:
                    events.append(XbusIssue(XbusIssueKind.BAD_PAYLOAD, self._base + start,
                                            total, f"MTData2: {exc}"))
            else:
                events.append(ReceivedMessage(message, self._base + start))
            pos = start + total
        del buf[:pos]
        self._base += pos
        return events

    def finish(self) -> list[XbusEvent]:
        events: list[XbusEvent] = []
        if self._buf:
            if self._buf[:2] == b"\xfa\xff":
                self._flush_garbage(events)
                events.append(XbusIssue(XbusIssueKind.TRUNCATED, self._base, len(self._buf),
                                        f"stream ended inside a message ({len(self._buf)} "
                                        "bytes)"))
            else:
                self._garbage(self._base, len(self._buf))
            self._base += len(self._buf)
            self._buf.clear()
        self._flush_garbage(events)
        return events
