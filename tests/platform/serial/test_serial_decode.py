"""Capture decoders: JSON lines, every fault with its offset, exit codes."""

from __future__ import annotations

import io
import json

from hypothesis import given, settings
from hypothesis import strategies as st

from aaubot.platform.serial.commands import decode_fts_file, decode_imu_file
from aaubot.platform.serial.decode import EXIT_OK, EXIT_UNUSABLE, decode_fts, decode_imu
from aaubot.platform.serial.lorenz import LorenzCommand, Telegram, encode_sosm_frame
from aaubot.platform.serial.xsens import MtData2, XsensMid, encode_message, encode_mtdata2


def run(fn, data: bytes) -> tuple[int, list[dict]]:
    out = io.StringIO()
    code = fn(io.BytesIO(data), out)
    return code, [json.loads(line) for line in out.getvalue().splitlines()]


def fts_capture() -> tuple[bytes, int]:
    hello = Telegram(LorenzCommand.HELLO, 0xFF, 4, bytes([4])).encode()
    ack = Telegram(LorenzCommand.ACK, 0xFF, 4).encode()
    frames = [encode_sosm_frame(100 + 37 * k, -5 * k * k, k) for k in range(30)]
    del frames[15]                                  # a lost frame
    garbage_at = len(hello + ack + b"".join(frames[:20]))
    data = hello + ack + b"".join(frames[:20]) + b"\xaa\xbb" + b"".join(frames[20:])
    return data, garbage_at


def test_decode_fts_capture():
    data, garbage_at = fts_capture()
    code, lines = run(decode_fts, data)
    assert code == EXIT_OK
    kinds = [line["type"] for line in lines]
    assert kinds[:2] == ["telegram", "telegram"] and kinds[-1] == "summary"
    assert lines[0]["command"] == "HELLO" and lines[0]["parameters"] == "04"
    frames = [line for line in lines if line["type"] == "sosm_frame"]
    counters = [f["counter"] for f in frames]
    assert 15 not in counters and counters[:15] == list(range(15))
    assert frames[0]["shear_counts"] == 100 and frames[2]["bending_counts"] == -20
    errors = [line for line in lines if line["type"] == "error"]
    assert any(e["kind"] == "counter_gap" and e["length"] == 1 for e in errors)
    assert any(e["kind"] == "garbage" and e["offset"] == garbage_at for e in errors)
    summary = lines[-1]
    assert summary["frames"] == len(frames) and summary["lost_frames"] == 1
    assert summary["bytes"] == len(data) and summary["usable"] is True


def test_decode_fts_unusable_inputs():
    for data in (b"", b"\x00" * 100, bytes(range(3, 200))):
        code, lines = run(decode_fts, data)
        assert code == EXIT_UNUSABLE and lines[-1]["usable"] is False


def test_decode_rejects_text_streams_without_traceback():
    out = io.StringIO()
    assert decode_fts(io.StringIO("not bytes"), out) == EXIT_UNUSABLE
    assert json.loads(out.getvalue().splitlines()[0])["kind"] == "read_error"


def test_decode_imu_capture():
    packets = [encode_message(XsensMid.MTDATA2, encode_mtdata2(
        MtData2(packet_counter=k, quaternion_wxyz=(1.0, 0.0, 0.0, 0.0)))) for k in range(10)]
    bad = bytearray(packets[4])
    bad[-1] ^= 0x55
    data = encode_message(XsensMid.GOTO_MEASUREMENT_ACK) + b"".join(packets[:4]) + bytes(bad) + \
        b"".join(packets[5:])
    code, lines = run(decode_imu, data)
    assert code == EXIT_OK
    assert lines[0] == {"type": "message", "offset": 0, "mid": "GOTO_MEASUREMENT_ACK", "data": ""}
    counters = [line["packet_counter"] for line in lines if line["type"] == "mtdata2"]
    assert counters == [0, 1, 2, 3, 5, 6, 7, 8, 9]
    errors = [line for line in lines if line["type"] == "error"]
    assert errors[0]["kind"] == "bad_checksum"
    assert errors[0]["offset"] == 5 + sum(len(p) for p in packets[:4])
    assert lines[-1]["lost_packets"] == 1


def test_decode_imu_unusable():
    code, lines = run(decode_imu, b"\x12" * 50)
    assert code == EXIT_UNUSABLE and lines[-1]["errors"] == 1


def test_file_wrappers(tmp_path):
    data, _ = fts_capture()
    path = tmp_path / "fts.bin"
    path.write_bytes(data)
    out = io.StringIO()
    assert decode_fts_file(str(path), out) == EXIT_OK
    assert json.loads(out.getvalue().splitlines()[-1])["type"] == "summary"
    out = io.StringIO()
    assert decode_imu_file(str(path), out) == EXIT_UNUSABLE   # not an Xsens capture


@settings(max_examples=200)
@given(st.binary(max_size=500))
def test_decoders_emit_valid_json_for_any_input(data):
    for fn in (decode_fts, decode_imu):
        code, lines = run(fn, data)
        assert code in (EXIT_OK, EXIT_UNUSABLE)
        assert lines[-1]["type"] == "summary"
        assert (code == EXIT_OK) == lines[-1]["usable"]
