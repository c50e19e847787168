"""CAN 2.0A frame timing: CRC-15, bit stuffing, frame lengths, worst-case bounds."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aaubot.platform.can import timing as T


def test_crc15_check_value():
    # CRC-15/CAN catalogue check value of the ASCII string "123456789" is 0x059E.
    assert T.crc15_bytes(b"123456789") == 0x059E
    bits = "".join(format(b, "08b") for b in b"123456789")
    assert T.crc15_bits(bits) == 0x059E


def test_all_zero_frame_hand_computed():
    # ID 0x000, DLC 0: SOF..DLC are 19 zeros and the CRC of zeros is 0, so the stuffed
    # region is 34 zeros; a stuff '1' follows zeros 5, 10, ..., 30 (each stuff bit starts
    # a new run): 6 stuff bits.  34 + 6 + 10 (CRC del, ACK, ACK del, EOF) + 3 IFS = 53.
    assert T.unstuffed_bits(0, b"") == "0" * 34
    assert T.count_stuff_bits("0" * 34) == 6
    assert T.frame_bits(0, b"") == 53
    assert T.wire_bits(0, b"") == ("00000" + "1") * 6 + "0000" + "1" + "0" + "1" + "1" * 10


def test_stuffing_rule_by_hand():
    # 11111 -> stuff 0; the stuff bit counts: 0 followed by 0000 is another run of five.
    assert T.stuff("11111") == "111110"
    assert T.stuff("111110000") == "1111100000" + "1"
    assert T.stuff("1111") == "1111"
    assert T.stuff("1010101010") == "1010101010"


def test_nominal_and_worst_case_lengths():
    # PROTOCOLS.md / Davis et al. 2007: 8 data bytes -> 111 bits unstuffed, 135 worst case.
    assert T.unstuffed_frame_bits(8) == 111
    assert T.worst_case_frame_bits(8) == 135
    assert T.worst_case_frame_bits(0) == 47 + 8  # floor(33 / 4) = 8
    assert T.worst_case_frame_bits(2) == 63 + 12  # floor(49 / 4) = 12
    with pytest.raises(ValueError):
        T.worst_case_frame_bits(9)


def test_frame_time_at_one_megabit():
    # A frame's bus time is its bits at 1 us each (tolerance: float rounding only).
    assert T.frame_time_s(0, b"") == pytest.approx(53e-6, rel=1e-12)


def test_fast_length_matches_reference_implementation():
    rng = random.Random(7)
    for _ in range(3000):
        cid = rng.randrange(0x800)
        data = bytes(rng.choice((0, 0xFF, rng.randrange(256))) for _ in range(rng.randrange(9)))
        body = T.unstuffed_bits(cid, data)
        assert T.frame_bits.__wrapped__(cid, data) == len(T.stuff(body)) + 13
        assert T.count_stuff_bits_fast(body) == T.count_stuff_bits(body)


@settings(max_examples=400, deadline=None)
@given(st.integers(0, 0x7FF), st.binary(max_size=8))
def test_stuffing_never_exceeds_worst_case_bound(cid, data):
    n = T.frame_bits(cid, data)
    assert T.unstuffed_frame_bits(len(data)) <= n <= T.worst_case_frame_bits(len(data))
    wire = T.wire_bits(cid, data)
    assert len(wire) == n
    assert "000000" not in wire[:-13] and "111111" not in wire[:-13]  # stuffed region


def test_identifier_range_checked():
    with pytest.raises(ValueError, match="0x7FF"):
        T.frame_bits(0x800, b"")
