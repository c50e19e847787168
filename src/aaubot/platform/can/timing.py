"""Bit-level timing of CAN 2.0A frames at 1 Mbit/s: CRC-15, bit stuffing, frame length.

A CAN 2.0A (11-bit identifier) data frame on the wire, in order (ISO 11898-1):

    SOF(1) ID(11) RTR(1) IDE(1) r0(1) DLC(4) DATA(8n) CRC(15)   <- stuffed region, 34 + 8n bits
    CRC delimiter(1) ACK slot(1) ACK delimiter(1) EOF(7)        <- fixed form, 10 bits
    IFS(3)                                                       <- intermission before the next SOF

The CRC-15 (polynomial x^15+x^14+x^10+x^8+x^7+x^4+x^3+1 = 0x4599, initial value 0) is
computed over SOF..DATA; after five equal consecutive bits in SOF..CRC the transmitter
inserts one complementary stuff bit, which itself counts towards the next run.

Unstuffed length: 47 + 8n bits (111 for 8 bytes).  Worst-case stuffing of the g = 34 + 8n
stuffable bits is floor((g - 1) / 4) (every stuff bit after the first completes a run of
four payload bits plus itself), so the worst-case frame is 135 bits for 8 bytes, 55 bits for
an empty frame such as SYNC (PROTOCOLS.md; Davis et al., Real-Time Systems 35, 2007).  The
seed (ch. 3.2, eq. 3.1) budgets 20 % stuffing; the exact worst case of an 8-byte frame is
24 / 111 = 21.6 % (deviation C1).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

BITRATE_BPS = 1_000_000
"""CAN bit rate of every AAU-BOT1 bus, bit/s (seed 3.2.3: 1 Mbit/s)."""

CRC15_POLY = 0x4599
STUFF_RUN = 5
"""After this many equal bits a stuff bit of the opposite level is inserted."""

FIXED_TAIL_BITS = 10  # CRC delimiter 1 + ACK slot 1 + ACK delimiter 1 + EOF 7
IFS_BITS = 3  # intermission
HEADER_BITS = 19  # SOF 1 + ID 11 + RTR 1 + IDE 1 + r0 1 + DLC 4
CRC_BITS = 15
MAX_STANDARD_ID = 0x7FF


def stuffable_bits(dlc: int) -> int:
    """Bits subject to stuffing, SOF..CRC: 34 + 8 * dlc (data bytes, not the DLC code)."""
    _check_dlc(dlc)
    return HEADER_BITS + 8 * dlc + CRC_BITS


def unstuffed_frame_bits(dlc: int) -> int:
    """Frame length without stuffing, IFS included: 47 + 8 * dlc (111 for 8 bytes)."""
    return stuffable_bits(dlc) + FIXED_TAIL_BITS + IFS_BITS


def worst_case_stuff_bits(dlc: int) -> int:
    """Upper bound of stuff bits: floor((34 + 8 * dlc - 1) / 4) (24 for 8 bytes)."""
    return (stuffable_bits(dlc) - 1) // 4


def worst_case_frame_bits(dlc: int) -> int:
    """Worst-case frame length, IFS included: 47 + 8n + floor((33 + 8n) / 4) (135 for 8 bytes)."""
    return unstuffed_frame_bits(dlc) + worst_case_stuff_bits(dlc)


def _check_dlc(dlc: int) -> None:
    if not 0 <= dlc <= 8:
        raise ValueError(f"CAN 2.0 data length must be 0..8 bytes, got {dlc}")


def crc15_bits(bits: str) -> int:
    """CRC-15/CAN of a bit string ('0'/'1'), MSB first, initial value 0."""
    crc = 0
    for b in bits:
        top = ((crc >> 14) & 1) ^ (b == "1")
        crc = (crc << 1) & 0x7FFF
        if top:
            crc ^= CRC15_POLY
    return crc


def _crc15_byte_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 7
        for _ in range(8):
            crc <<= 1
            if crc & 0x8000:
                crc ^= CRC15_POLY
        table.append(crc & 0x7FFF)
    return tuple(table)


_CRC_TABLE = _crc15_byte_table()


def crc15_bytes(data: bytes) -> int:
    """CRC-15/CAN of whole bytes (table-driven; check value of b"123456789" is 0x059E)."""
    crc = 0
    for byte in data:
        crc = ((crc << 8) & 0x7FFF) ^ _CRC_TABLE[((crc >> 7) ^ byte) & 0xFF]
    return crc


def unstuffed_bits(can_id: int, data: bytes = b"", remote: bool = False) -> str:
    """SOF..CRC of a CAN 2.0A frame as a '0'/'1' string, before stuffing (34 + 8n bits)."""
    if not 0 <= can_id <= MAX_STANDARD_ID:
        raise ValueError(f"CAN 2.0A identifier must be 0..0x7FF, got {can_id:#x}")
    dlc = 0 if remote else len(data)
    _check_dlc(len(data))
    head = "0" + format(can_id, "011b") + ("1" if remote else "0") + "00" + format(dlc, "04b")
    body = head + ("" if remote else "".join(format(b, "08b") for b in data))
    return body + format(crc15_bits(body), "015b")


def stuff(bits: str) -> str:
    """Insert a complementary bit after every run of five equal bits (stuff bits count)."""
    out = []
    run_level = ""
    run = 0
    for b in bits:
        out.append(b)
        if b == run_level:
            run += 1
        else:
            run_level, run = b, 1
        if run == STUFF_RUN:
            s = "1" if b == "0" else "0"
            out.append(s)
            run_level, run = s, 1
    return "".join(out)


def count_stuff_bits(bits: str) -> int:
    """Number of stuff bits :func:`stuff` inserts into ``bits`` (no string is built)."""
    n = 0
    run_level = ""
    run = 0
    for b in bits:
        if b == run_level:
            run += 1
            if run == STUFF_RUN:
                n += 1
                run_level = "1" if b == "0" else "0"
                run = 1
        else:
            run_level, run = b, 1
    return n


def wire_bits(can_id: int, data: bytes = b"", remote: bool = False) -> str:
    """The frame exactly as on the wire: stuffed SOF..CRC, then CRC delimiter '1',
    ACK slot '0' (acknowledged by a receiver), ACK delimiter '1', EOF '1111111' and
    the 3-bit intermission '111'."""
    return stuff(unstuffed_bits(can_id, data, remote)) + "1" + "0" + "1" + "1" * 7 + "1" * 3


def _crc15_fast(head19: int, data: bytes) -> int:
    """CRC-15 of the 19 header bits followed by ``data``: 3 bits bitwise, then bytes."""
    crc = 0
    for shift in (18, 17, 16):
        top = ((crc >> 14) ^ (head19 >> shift)) & 1
        crc = (crc << 1) & 0x7FFF
        if top:
            crc ^= CRC15_POLY
    for byte in (head19 >> 8 & 0xFF, head19 & 0xFF) + tuple(data):
        crc = ((crc << 8) & 0x7FFF) ^ _CRC_TABLE[((crc >> 7) ^ byte) & 0xFF]
    return crc


def count_stuff_bits_fast(bits: str) -> int:
    """Stuff bits of ``bits`` found with ``str.find``: at the first run of five equal bits
    a complementary stuff bit follows, and the scan continues from that stuff bit (it
    counts towards the next run).  Same result as :func:`count_stuff_bits`."""
    n = 0
    while True:
        i = bits.find("00000")
        j = bits.find("11111")
        if i < 0 and j < 0:
            return n
        k = j if i < 0 or (0 <= j < i) else i
        n += 1
        bits = ("1" if bits[k] == "0" else "0") + bits[k + 5:]


@lru_cache(maxsize=65536)
def frame_bits(can_id: int, data: bytes = b"", remote: bool = False) -> int:
    """Exact length in bits of this frame on the wire, stuffing and 3-bit IFS included."""
    if not 0 <= can_id <= MAX_STANDARD_ID:
        raise ValueError(f"CAN 2.0A identifier must be 0..0x7FF, got {can_id:#x}")
    _check_dlc(len(data))
    dlc = 0 if remote else len(data)
    payload = b"" if remote else data
    head19 = (can_id << 7) | ((1 if remote else 0) << 6) | dlc  # SOF=0 is the top bit
    crc = _crc15_fast(head19, payload)
    n_body = HEADER_BITS + 8 * len(payload)
    word = (head19 << (8 * len(payload))) | int.from_bytes(payload, "big")
    body = format((word << CRC_BITS) | crc, f"0{n_body + CRC_BITS}b")
    return len(body) + count_stuff_bits_fast(body) + FIXED_TAIL_BITS + IFS_BITS


def frame_time_s(can_id: int, data: bytes = b"", remote: bool = False,
                 bitrate_bps: int = BITRATE_BPS) -> float:
    """Time this frame occupies the bus, s: frame_bits / bitrate."""
    return frame_bits(can_id, bytes(data), remote) / bitrate_bps


@dataclass(frozen=True)
class FrameBudget:
    """Bit counts of one frame slot of a cyclic plan (data length known, content not)."""

    can_id: int
    dlc: int
    nominal_bits: int  # without stuffing, IFS included
    worst_bits: int  # worst-case stuffing, IFS included

    @classmethod
    def of(cls, can_id: int, dlc: int) -> FrameBudget:
        return cls(can_id, dlc, unstuffed_frame_bits(dlc), worst_case_frame_bits(dlc))


__all__ = ["BITRATE_BPS", "FrameBudget", "count_stuff_bits", "crc15_bits", "crc15_bytes",
           "frame_bits", "frame_time_s", "stuff", "unstuffed_bits", "unstuffed_frame_bits",
           "wire_bits", "worst_case_frame_bits", "worst_case_stuff_bits"]
