"""CAN capture decoding: candump text, bit-level captures, the CLI, and fuzzing."""

from __future__ import annotations

import io
import json
import random
import sys

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aaubot.cli import main
from aaubot.platform.can.capture import (
    bits_of_frames,
    decode_capture,
    pack_bits,
    parse_bits,
    parse_candump,
)
from aaubot.platform.can.timing import wire_bits


def _run_cli(monkeypatch, capsys, data: bytes, *args: str) -> tuple[int, list[dict], str]:
    class _Stdin:
        buffer = io.BytesIO(data)

    monkeypatch.setattr(sys, "stdin", _Stdin())
    rc = main(["platform", "decode", "can", *args])
    out, err = capsys.readouterr()
    return rc, [json.loads(line) for line in out.splitlines()], err


def test_candump_good_and_bad_lines(monkeypatch, capsys):
    text = (b"(0.000100) can2 080#\n"
            b"(0.000220) can2 193#E803000010270000\n"  # TxPDO1 of node 0x13 (left arm)
            b"(0.000300) can2 093#1186200000000000\n"  # EMCY following error
            b"this is not a frame\n"
            b"(0.000400) can2 7E5#01\n"  # unknown COB-ID
            b"(0.000500) can2 12345678#00\n"  # 29-bit identifier
            b"(0.000600) can2 193#E8030000\n")  # TxPDO1 too short
    rc, recs, _ = _run_cli(monkeypatch, capsys, text)
    assert rc == 0  # every error recoverable
    frames = [r for r in recs if r["type"] == "frame"]
    errors = [r for r in recs if r["type"] == "error"]
    assert [f["kind"] for f in frames] == ["sync", "txpdo1", "emcy", "unknown", "txpdo1"]
    assert frames[1]["velocity_rpm"] == 1000 and frames[1]["position_qc"] == 10000
    assert frames[2]["error"] == "following_error"
    offsets = [e["offset"] for e in errors]
    # byte offsets of the bad lines: garbage, unknown id, 29-bit id, short TxPDO
    starts = [i for i in range(len(text)) if i == 0 or text[i - 1:i] == b"\n"]
    assert offsets == [starts[3], starts[4], starts[5], starts[6]]
    assert recs[-1]["type"] == "summary" and recs[-1]["usable"] is True


def test_unusable_input_exits_2(monkeypatch, capsys):
    rc, recs, err = _run_cli(monkeypatch, capsys, b"\x00\xff garbage \x01\n")
    assert rc == 2 and "unusable" in err
    assert recs[-1]["frames"] == 0
    rc, _, _ = _run_cli(monkeypatch, capsys, b"")
    assert rc == 2
    rc, recs, _ = _run_cli(monkeypatch, capsys, b"CANBITS1\x00\x00\x00\x00")
    assert rc == 2 and recs[0]["recoverable"] is False  # bit rate 0


def _frames():
    return [(0.0, 0x080, b""), (0.0001, 0x193, bytes.fromhex("e803000010270000")),
            (0.0003, 0x313, bytes.fromhex("00000000f4ffffff")), (0.0005, 0x501, b"\x0f\x00")]


def test_bit_capture_round_trip(monkeypatch, capsys):
    cap = pack_bits(bits_of_frames(_frames()))
    rc, recs, _ = _run_cli(monkeypatch, capsys, cap)
    assert rc == 0
    frames = [r for r in recs if r["type"] == "frame"]
    assert [(int(f["cob_id"], 16), bytes.fromhex(f["data"])) for f in frames] == \
        [(c, d) for _, c, d in _frames()]
    # start times are the bit offsets at 1 Mbit/s (11 idle bits of lead-in)
    assert frames[1]["bit_offset"] == 100 + 11


def _levels_with(frames_bits: str) -> bytes:
    return pack_bits("1" * 11 + frames_bits + "1" * 11)


def test_bit_errors_are_reported_with_offsets():
    good = wire_bits(0x193, bytes.fromhex("e803000010270000"))
    # broken stuffing: turn the first stuff bit into a sixth equal bit
    i = good.find("00000") + 5
    stuffed_bad = good[:i] + good[i - 1] + good[i + 1:]
    recs, s = decode_capture(_levels_with(stuffed_bad + "1" * 11 + good))
    errs = [r for r in recs if r["type"] == "error"]
    assert errs and "stuff error" in errs[0]["error"] and errs[0]["bit_offset"] == 11 + i
    assert s.frames == 1  # resynchronised on the next frame after bus idle
    # CRC error: flip one data bit that does not create a stuffing violation
    body = list(good)
    j = 40
    body[j] = "1" if body[j] == "0" else "0"
    flipped = "".join(body)
    recs, s = decode_capture(_levels_with(flipped))
    msgs = [r["error"] for r in recs if r["type"] == "error"]
    assert msgs and ("CRC error" in msgs[0] or "stuff error" in msgs[0])
    # truncated frame
    recs, s = decode_capture(pack_bits("1" * 11 + good[:60]))
    assert any("truncated" in r.get("error", "") for r in recs)
    # no acknowledgement: decoded, flagged
    nack = good[:-12] + "1" + good[-11:]
    recs, _ = decode_capture(_levels_with(nack))
    assert [r.get("acked") for r in recs if r["type"] == "frame"] == [False]


def test_crc_error_specifically():
    # Find a single-bit flip that leaves the stuffing valid, so the CRC must catch it.
    rng = random.Random(3)
    good = wire_bits(0x285, bytes(rng.randrange(256) for _ in range(8)))
    for j in range(20, 80):
        bad = good[:j] + ("1" if good[j] == "0" else "0") + good[j + 1:]
        if "000000" in bad[:-13] or "111111" in bad[:-13]:
            continue
        recs, _ = decode_capture(_levels_with(bad))
        msgs = [r["error"] for r in recs if r["type"] == "error"]
        if msgs and "CRC error" in msgs[0]:
            return
    pytest.fail("no single-bit flip produced a CRC error")


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400))
def test_fuzz_candump_parser_never_raises(data):
    items = list(parse_candump(data))
    for it in items:
        assert 0 <= it.offset <= len(data)
    recs, summary = decode_capture(data, "candump")
    assert summary.frames + summary.errors >= 0


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300))
def test_fuzz_bit_parser_never_raises(data):
    cap = b"CANBITS1" + (1_000_000).to_bytes(4, "little") + data
    for it in parse_bits(cap):
        assert 0 <= it.offset <= len(cap)
    decode_capture(cap)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 0x7FF), st.binary(max_size=8)), min_size=1,
                max_size=6))
def test_fuzz_bit_round_trip(frames):
    timed = [(k * 2e-4, cid, data) for k, (cid, data) in enumerate(frames)]
    recs, summary = decode_capture(pack_bits(bits_of_frames(timed)))
    got = [(int(r["cob_id"], 16), bytes.fromhex(r["data"])) for r in recs
           if r["type"] == "frame"]
    assert got == [(c, d) for _, c, d in timed]
    assert summary.unrecoverable == 0
