"""CAN captures: two formats, a robust decoder, and writers from a simulated bus trace.

Formats (``docs/platform-can.md``):

``candump`` text, as written by ``candump -L`` (Linux can-utils) and read by python-can's
``CanutilsLogReader``: one frame per line, ``(<seconds>) <interface> <ID>#<hex data>``,
``<ID>#R`` for a remote frame, e.g. ``(12.000123) can2 182#E803000010270000``.

``bits``: the bus level sampled once per bit time, as a logic analyser records it.  An
8-byte header ``b"CANBITS1"``, a little-endian u32 bit rate (bit/s), then the levels packed
MSB first, 1 = recessive (idle), 0 = dominant.  Decoding does what a CAN controller does:
wait for bus idle (11 recessive bits), read SOF, remove stuff bits (a sixth equal bit is a
stuff error), check the CRC-15, the fixed-form bits and the ACK slot.

Every bad frame or line is reported with its offset (bytes; for bit captures also bits)
and the decoder resynchronises; it never raises on any input.  Decoded frames are named
with the PDO plan (seed App. J, K): SYNC, NMT, EMCY, TxPDOs, command RxPDOs, the control
word, SDO and heartbeat; other COB-IDs are reported as unknown.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

from aaubot.platform.can.od import EmcyCode
from aaubot.platform.can.plan import COB_CONTROLWORD, PdoPlan, TxPdo
from aaubot.platform.can.timing import BITRATE_BPS, crc15_bits, wire_bits
from aaubot.robot.wiring import MOTORS_BY_INDEX
from aaubot.robotio.interface import AmplifierMode

BITS_MAGIC = b"CANBITS1"
BITS_HEADER = struct.Struct("<8sI")
IDLE_BITS = 11  # recessive bits that mean "bus idle" (bus integration, ISO 11898-1)
MAX_LINE = 4096


@dataclass(frozen=True)
class RawFrame:
    """A frame read from a capture, before interpretation."""

    offset: int  # byte offset of the line / of the byte holding SOF
    can_id: int
    data: bytes
    remote: bool = False
    time_s: float | None = None
    channel: str | None = None
    bit_offset: int | None = None
    acked: bool = True


@dataclass(frozen=True)
class CaptureError:
    """A bad line or frame: where, what, and whether decoding could go on."""

    offset: int
    message: str
    recoverable: bool = True
    bit_offset: int | None = None

    def to_json(self) -> dict:
        out = {"type": "error", "offset": self.offset, "error": self.message,
               "recoverable": self.recoverable}
        if self.bit_offset is not None:
            out["bit_offset"] = self.bit_offset
        return out


@dataclass
class DecodeSummary:
    frames: int = 0
    errors: int = 0
    unrecoverable: int = 0
    unknown_cob_ids: dict[int, int] = field(default_factory=dict)
    format: str = "candump"

    @property
    def usable(self) -> bool:
        return self.frames > 0 and self.unrecoverable == 0

    def to_json(self) -> dict:
        return {"type": "summary", "format": self.format, "frames": self.frames,
                "errors": self.errors, "unrecoverable_errors": self.unrecoverable,
                "unknown_cob_ids": {f"0x{k:03X}": v for k, v in
                                    sorted(self.unknown_cob_ids.items())},
                "usable": self.usable}


# ---- candump text ------------------------------------------------------------------------

_CANDUMP = re.compile(
    rb"^\s*\((?P<ts>[0-9]+(?:\.[0-9]*)?)\)\s+(?P<ch>[A-Za-z0-9_.\-]{1,32})\s+"
    rb"(?P<id>[0-9A-Fa-f]{1,8})#(?P<data>R[0-8]?|(?:[0-9A-Fa-f]{2})*)\s*$")


def parse_candump(data: bytes) -> Iterator[RawFrame | CaptureError]:
    """Frames and errors of a candump log, in input order."""
    offset = 0
    for raw_line in data.splitlines(keepends=True):
        line = raw_line.rstrip(b"\r\n")
        here = offset
        offset += len(raw_line)
        if not line.strip() or line.lstrip().startswith(b"#"):
            continue
        if len(line) > MAX_LINE:
            yield CaptureError(here, f"line longer than {MAX_LINE} bytes")
            continue
        m = _CANDUMP.match(line)
        if m is None:
            yield CaptureError(here, f"not a candump line: {_show(line)}")
            continue
        id_text = m.group("id")
        can_id = int(id_text, 16)
        if len(id_text) > 3 or can_id > 0x7FF:
            yield CaptureError(here, f"identifier {id_text.decode()} is not CAN 2.0A (11 bit)")
            continue
        payload = m.group("data")
        remote = payload.startswith(b"R")
        body = b"" if remote else bytes.fromhex(payload.decode())
        if len(body) > 8:
            yield CaptureError(here, f"{len(body)} data bytes (CAN 2.0 carries at most 8)")
            continue
        yield RawFrame(here, can_id, body, remote, float(m.group("ts")),
                       m.group("ch").decode())


def _show(line: bytes) -> str:
    text = line[:60].decode("ascii", "replace")
    return repr(text + ("..." if len(line) > 60 else ""))


def format_candump(frames: Iterable[tuple[float, str, int, bytes]]) -> str:
    """candump -L lines from (time s, channel, id, data)."""
    return "".join(f"({t:.6f}) {ch} {cid:03X}#{data.hex().upper()}\n"
                   for t, ch, cid, data in frames)


# ---- bit-level capture -------------------------------------------------------------------

def pack_bits(levels: str, bitrate_bps: int = BITRATE_BPS) -> bytes:
    """A ``bits`` capture of a '0'/'1' level string (padded with recessive bits)."""
    pad = (-len(levels)) % 8
    levels = levels + "1" * pad
    body = int(levels, 2).to_bytes(len(levels) // 8, "big") if levels else b""
    return BITS_HEADER.pack(BITS_MAGIC, bitrate_bps) + body


def bits_of_frames(frames: Iterable[tuple[float, int, bytes]],
                   bitrate_bps: int = BITRATE_BPS) -> str:
    """Bus levels of frames that start at the given times (s); idle bus between them."""
    out: list[str] = ["1" * IDLE_BITS]
    bit_now = IDLE_BITS
    for t_start, can_id, data in sorted(frames):
        start_bit = max(bit_now, int(round(t_start * bitrate_bps)) + IDLE_BITS)
        out.append("1" * (start_bit - bit_now))
        bits = wire_bits(can_id, data)
        out.append(bits)
        bit_now = start_bit + len(bits)
    out.append("1" * IDLE_BITS)
    return "".join(out)


def parse_bits(data: bytes) -> Iterator[RawFrame | CaptureError]:
    """Frames and errors of a ``bits`` capture."""
    if len(data) < BITS_HEADER.size or not data.startswith(BITS_MAGIC):
        yield CaptureError(0, "not a CAN bit capture (missing CANBITS1 header)", False)
        return
    _, bitrate = BITS_HEADER.unpack_from(data)
    if not 10_000 <= bitrate <= 1_000_000:
        yield CaptureError(8, f"bit rate {bitrate} bit/s outside CAN's 10 k..1 M", False)
        return
    body = data[BITS_HEADER.size:]
    levels = format(int.from_bytes(body, "big"), f"0{8 * len(body)}b") if body else ""
    yield from _decode_levels(levels, bitrate, BITS_HEADER.size)


def _decode_levels(levels: str, bitrate: int, header: int) -> Iterator[RawFrame | CaptureError]:
    n = len(levels)
    i = 0

    def where(bit: int) -> int:
        return header + bit // 8

    synced = False
    while i < n:
        if not synced:  # bus integration: 11 recessive bits
            j = levels.find("1" * IDLE_BITS, i)
            if j < 0:
                return
            i = j + IDLE_BITS
            synced = True
            continue
        k = levels.find("0", i)  # SOF
        if k < 0:
            return
        sof = k
        result = _read_frame(levels, sof)
        if isinstance(result, tuple):
            frame_bits_used, can_id, payload, remote, acked, err = result
            if err is not None:
                yield CaptureError(where(err[0]), err[1], True, err[0])
                i = err[0] + 1
                synced = False
                continue
            yield RawFrame(where(sof), can_id, payload, remote, sof / bitrate, None, sof, acked)
            i = sof + frame_bits_used
        else:  # truncated
            yield CaptureError(where(sof), result, True, sof)
            return


def _read_frame(levels: str, sof: int):
    """Read one frame from SOF; returns (bits used, id, data, remote, acked, error|None)
    or a string for a truncated capture."""
    n = len(levels)
    pos = sof
    raw: list[str] = []
    run_level = ""
    run = 0

    def take(count: int):
        """Read ``count`` destuffed bits; returns the string or (bit, message) / None."""
        nonlocal pos, run_level, run
        out = []
        while len(out) < count:
            if pos >= n:
                return None
            b = levels[pos]
            if run == 5:  # this must be a stuff bit
                if b == run_level:
                    return (pos, "stuff error: six equal consecutive bits")
                run_level, run = b, 1
                pos += 1
                continue
            out.append(b)
            if b == run_level:
                run += 1
            else:
                run_level, run = b, 1
            pos += 1
        return "".join(out)

    fields = take(19)  # SOF ID RTR IDE r0 DLC
    if fields is None:
        return "truncated frame: capture ends inside the header"
    if isinstance(fields, tuple):
        return (0, 0, b"", False, True, fields)
    raw.append(fields)
    can_id = int(fields[1:12], 2)
    remote = fields[12] == "1"
    if fields[13] == "1":
        return (0, can_id, b"", remote, True,
                (sof + 13, "extended (29-bit) frame: only CAN 2.0A is used here"))
    dlc_code = int(fields[15:19], 2)
    n_data = 0 if remote else min(dlc_code, 8)
    data_bits = take(8 * n_data) if n_data else ""
    if data_bits is None:
        return "truncated frame: capture ends inside the data field"
    if isinstance(data_bits, tuple):
        return (0, can_id, b"", remote, True, data_bits)
    raw.append(data_bits)
    crc_bits = take(15)
    if crc_bits is None:
        return "truncated frame: capture ends inside the CRC"
    if isinstance(crc_bits, tuple):
        return (0, can_id, b"", remote, True, crc_bits)
    if run == 5:  # a stuff bit follows the last CRC bit too
        if pos >= n:
            return "truncated frame: capture ends inside the CRC"
        if levels[pos] == run_level:
            return (0, can_id, b"", remote, True,
                    (pos, "stuff error: six equal consecutive bits"))
        pos += 1
    tail_start = pos
    if pos + 10 > n:
        return "truncated frame: capture ends before the end of frame"
    tail = levels[pos:pos + 10]
    payload = bytes(int(data_bits[8 * k:8 * k + 8], 2) for k in range(n_data))
    if crc15_bits("".join(raw)) != int(crc_bits, 2):
        return (0, can_id, payload, remote, True,
                (tail_start - 15, f"CRC error in frame {can_id:03X}: received "
                 f"{int(crc_bits, 2):#06x}, computed {crc15_bits(''.join(raw)):#06x}"))
    if tail[0] != "1":
        return (0, can_id, payload, remote, True, (tail_start, "form error: CRC delimiter"))
    if tail[2] != "1":
        return (0, can_id, payload, remote, True, (tail_start + 2, "form error: ACK delimiter"))
    if tail[3:10] != "1" * 7:
        bad = tail_start + 3 + tail[3:10].index("0")
        return (0, can_id, payload, remote, True, (bad, "form error: end of frame"))
    acked = tail[1] == "0"
    return (tail_start + 10 - sof, can_id, payload, remote, acked, None)


# ---- interpretation ----------------------------------------------------------------------

class FrameInterpreter:
    """Names frames with the PDO plan (all modes' command frames are recognised)."""

    def __init__(self, plan: PdoPlan | None = None):
        self.plan = plan or PdoPlan()
        self.nodes = {m.node_id: m for m in MOTORS_BY_INDEX}
        self.commands = {}
        for mode in (AmplifierMode.VELOCITY, AmplifierMode.POSITION, AmplifierMode.CURRENT):
            for f in PdoPlan(mode, self.plan.tx_pdos).command_frames:
                self.commands[f.cob_id] = (mode, f)

    def interpret(self, f: RawFrame) -> tuple[dict, str | None]:
        """JSON record of a frame and an error message if it does not fit the plan."""
        cid, data = f.can_id, f.data
        rec: dict = {"type": "frame", "offset": f.offset, "cob_id": f"0x{cid:03X}",
                     "dlc": len(data), "data": data.hex()}
        if f.time_s is not None:
            rec["time_s"] = f.time_s
        if f.channel is not None:
            rec["channel"] = f.channel
        if f.bit_offset is not None:
            rec["bit_offset"] = f.bit_offset
        if not f.acked:
            rec["acked"] = False
        if f.remote:
            rec["kind"] = "remote"
            return rec, None
        node = cid & 0x7F
        base = cid & 0x780
        if cid == 0x000:
            rec["kind"] = "nmt"
            if len(data) != 2:
                return rec, "NMT frame must have 2 bytes"
            rec.update(command=data[0], node=data[1])
        elif cid == 0x080:
            rec["kind"] = "sync"
        elif base == 0x080 and node in self.nodes:
            rec.update(kind="emcy", node=node, motor=self.nodes[node].name)
            if len(data) != 8:
                return rec, "EMCY frame must have 8 bytes"
            code = struct.unpack_from("<H", data)[0]
            rec.update(code=f"0x{code:04X}", error=EmcyCode.describe(code),
                       error_register=data[2])
        elif base in (0x180, 0x280, 0x380) and node in self.nodes:
            tx = TxPdo(base // 0x100)
            rec.update(kind=f"txpdo{tx.value}", node=node, motor=self.nodes[node].name)
            if len(data) != tx.dlc:
                return rec, f"TxPDO{tx.value} must have {tx.dlc} bytes, got {len(data)}"
            values = struct.unpack("<ii" if tx is TxPdo.TX1 else "<ihh", data)
            names = {TxPdo.TX1: ("velocity_rpm", "position_qc"),
                     TxPdo.TX2: ("velocity_rpm", "current_ma", "potentiometer_mv"),
                     TxPdo.TX3: ("position_qc", "current_ma", "potentiometer_mv")}[tx]
            rec.update(dict(zip(names, values, strict=True)))
        elif cid in self.commands:
            mode, frame = self.commands[cid]
            rec.update(kind="command", mode=mode.name.lower(),
                       joints=[j.joint_name for j in frame.joints])
            if len(data) < frame.dlc:
                return rec, f"command frame 0x{cid:03X} must have {frame.dlc} bytes"
            fmt = "<" + ("h" if frame.slot_bytes == 2 else "i") * len(frame.joints)
            rec["setpoints"] = list(struct.unpack_from(fmt, data))
        elif cid == COB_CONTROLWORD:
            rec["kind"] = "controlword"
            if not 2 <= len(data) <= 7:  # control word + one mode byte per amplifier (P1)
                return rec, "control word frame must have 2 to 7 bytes"
            rec["controlword"] = f"0x{struct.unpack_from('<H', data)[0]:04X}"
            rec["modes"] = list(struct.unpack_from(f"<{len(data) - 2}b", data, 2))
        elif base in (0x580, 0x600) and node in self.nodes:
            rec.update(kind="sdo_response" if base == 0x580 else "sdo_request", node=node)
            if len(data) != 8:
                return rec, "SDO frame must have 8 bytes"
            rec.update(command=f"0x{data[0]:02X}", index=f"0x{data[2] << 8 | data[1]:04X}",
                       subindex=data[3])
        elif base == 0x700 and node in self.nodes:
            rec.update(kind="heartbeat", node=node)
            if len(data) != 1:
                return rec, "heartbeat frame must have 1 byte"
            rec["state"] = data[0] & 0x7F
        else:
            rec["kind"] = "unknown"
            return rec, f"unknown COB-ID 0x{cid:03X} (not in the PDO plan or Table K.1)"
        return rec, None


def detect_format(data: bytes) -> str:
    return "bits" if data.startswith(BITS_MAGIC) else "candump"


def decode_capture(data: bytes, fmt: str = "auto",
                   plan: PdoPlan | None = None) -> tuple[list[dict], DecodeSummary]:
    """Decode a capture into JSON records (frames and errors); never raises on bad data."""
    fmt = detect_format(data) if fmt == "auto" else fmt
    if fmt not in ("candump", "bits"):
        raise ValueError(f"capture format must be candump, bits or auto, got {fmt!r}")
    summary = DecodeSummary(format=fmt)
    interp = FrameInterpreter(plan)
    records: list[dict] = []
    source = parse_bits(data) if fmt == "bits" else parse_candump(data)
    for item in source:
        if isinstance(item, CaptureError):
            summary.errors += 1
            summary.unrecoverable += 0 if item.recoverable else 1
            records.append(item.to_json())
            continue
        rec, problem = interp.interpret(item)
        summary.frames += 1
        records.append(rec)
        if problem is not None:
            summary.errors += 1
            if rec.get("kind") == "unknown":
                summary.unknown_cob_ids[item.can_id] = summary.unknown_cob_ids.get(
                    item.can_id, 0) + 1
            records.append(CaptureError(item.offset, problem, True, item.bit_offset).to_json())
    return records, summary


__all__ = ["BITS_MAGIC", "CaptureError", "DecodeSummary", "FrameInterpreter", "RawFrame",
           "bits_of_frames", "decode_capture", "format_candump", "pack_bits", "parse_bits",
           "parse_candump"]
