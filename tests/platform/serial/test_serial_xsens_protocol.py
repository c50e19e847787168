"""Xsens Xbus framing, MTData2 items and the stream parser."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aaubot.errors import ProtocolError
from aaubot.platform.serial.xsens import (
    DataId,
    MtData2,
    OutputSetting,
    ReceivedMessage,
    XbusIssue,
    XbusIssueKind,
    XbusMessage,
    XbusParser,
    XsensMid,
    decode_message,
    decode_mtdata2,
    decode_output_configuration,
    default_output_configuration,
    encode_message,
    encode_mtdata2,
    encode_output_configuration,
)

SAMPLE = MtData2(packet_counter=65535, sample_time_fine=123456789,
                 quaternion_wxyz=(0.9, 0.1, -0.3, 0.3), rate_of_turn_rad_s=(0.5, -1.25, 3.0),
                 acceleration_m_s2=(0.1, 0.2, 9.81))


def parse(data: bytes, chunk: int | None = None) -> list:
    p = XbusParser()
    out = []
    step = chunk or max(1, len(data))
    for k in range(0, len(data), step):
        out += p.feed(data[k:k + step])
    return out + p.finish()


def test_known_message_vectors():
    # the classic Xbus vectors: GoToConfig FA FF 30 00 D1, GoToMeasurement FA FF 10 00 F1
    assert encode_message(XsensMid.GOTO_CONFIG) == bytes.fromhex("faff3000d1")
    assert encode_message(XsensMid.GOTO_MEASUREMENT) == bytes.fromhex("faff1000f1")
    assert encode_message(XsensMid.RESET) == bytes.fromhex("faff4000c1")


def test_checksum_rule_sum_after_preamble_is_zero():
    for mid, data in ((0x36, bytes(range(40))), (0xC0, b"\xff" * 12), (0x42, b"\x04")):
        frame = encode_message(mid, data)
        assert sum(frame[1:]) % 256 == 0


def test_extended_length():
    data = bytes(range(256)) * 2
    frame = encode_message(0x36, data)
    assert frame[3] == 0xFF and struct.unpack(">H", frame[4:6])[0] == 512
    assert decode_message(frame) == XbusMessage(0x36, data)


@given(st.integers(0, 255), st.binary(max_size=600))
def test_message_round_trip(mid, data):
    assert decode_message(encode_message(mid, data)) == XbusMessage(mid, data)


def test_decode_message_errors():
    frame = bytearray(encode_message(0x30, b"\x01\x02"))
    frame[-1] ^= 1
    with pytest.raises(ProtocolError, match="checksum"):
        decode_message(bytes(frame))
    with pytest.raises(ProtocolError, match="length"):
        decode_message(encode_message(0x30, b"\x01\x02")[:-2])
    with pytest.raises(ProtocolError, match="preamble"):
        decode_message(b"\x00" + encode_message(0x30)[1:])


def test_mtdata2_round_trip_float32():
    decoded = decode_mtdata2(encode_mtdata2(SAMPLE))
    assert decoded.packet_counter == 65535 and decoded.sample_time_fine == 123456789
    # float32 carries 24 significant bits: relative error <= 2^-24 ~ 6e-8
    for name in ("quaternion_wxyz", "rate_of_turn_rad_s", "acceleration_m_s2"):
        np.testing.assert_allclose(getattr(decoded, name), getattr(SAMPLE, name), rtol=6e-8)
    imu = decoded.as_imu_sample()
    assert imu.orientation_wxyz.shape == (4,) and imu.acceleration_m_s2[2] == pytest.approx(9.81)


def test_mtdata2_item_layout():
    data = encode_mtdata2(MtData2(packet_counter=0x1234))
    assert data == bytes([0x10, 0x20, 0x02, 0x12, 0x34])


def test_mtdata2_float64_and_unknown_items():
    quat64 = struct.pack(">HB4d", DataId.QUATERNION | 0x3, 32, 1.0, 0.0, 0.0, 0.0)
    temperature = struct.pack(">HBf", 0x0810, 4, 25.0)   # not used here: skipped, listed
    decoded = decode_mtdata2(quat64 + temperature)
    assert decoded.quaternion_wxyz == (1.0, 0.0, 0.0, 0.0)
    assert decoded.unknown_ids == (0x0810,)


def test_mtdata2_errors():
    with pytest.raises(ProtocolError, match="overruns"):
        decode_mtdata2(struct.pack(">HB", DataId.QUATERNION, 16) + bytes(8))
    with pytest.raises(ProtocolError, match="expected 16"):
        decode_mtdata2(struct.pack(">HB", DataId.QUATERNION, 12) + bytes(12))
    with pytest.raises(ProtocolError, match="packet counter"):
        decode_mtdata2(struct.pack(">HB", DataId.PACKET_COUNTER, 4) + bytes(4))
    with pytest.raises(ProtocolError, match="truncated"):
        decode_mtdata2(b"\x10")


def test_output_configuration_round_trip():
    settings_ = default_output_configuration(200)
    data = encode_output_configuration(settings_)
    assert data[:4] == bytes([0x10, 0x20, 0xFF, 0xFF])   # packet counter with every packet
    assert decode_output_configuration(data) == settings_
    assert OutputSetting(DataId.QUATERNION, 200) in settings_


def test_parser_resumes_after_bad_checksum_and_garbage():
    good = encode_message(XsensMid.MTDATA2, encode_mtdata2(SAMPLE))
    bad = bytearray(good)
    bad[10] ^= 0xFF
    stream = b"\x00\x01\xfa" + bytes(bad) + good + b"\xfa\xff\x36"
    events = parse(stream, 5)
    received = [e for e in events if isinstance(e, ReceivedMessage)]
    assert len(received) == 1 and received[0].offset == 3 + len(bad)
    kinds = [e.kind for e in events if isinstance(e, XbusIssue)]
    assert XbusIssueKind.BAD_CHECKSUM in kinds and XbusIssueKind.TRUNCATED in kinds
    bad_cs = next(e for e in events if isinstance(e, XbusIssue) and
                  e.kind is XbusIssueKind.BAD_CHECKSUM)
    assert bad_cs.offset == 3


def test_parser_reports_bad_payload():
    broken = struct.pack(">HB", DataId.QUATERNION, 12) + bytes(12)
    events = parse(encode_message(XsensMid.MTDATA2, broken))
    assert [e.kind for e in events if isinstance(e, XbusIssue)] == [XbusIssueKind.BAD_PAYLOAD]


def test_parser_chunking_is_invisible():
    stream = b"".join(encode_message(XsensMid.MTDATA2, encode_mtdata2(
        MtData2(packet_counter=k, quaternion_wxyz=(1.0, 0.0, 0.0, 0.0)))) for k in range(50))
    for chunk in (1, 3, 17, None):
        got = [e.mtdata2.packet_counter for e in parse(stream, chunk)
               if isinstance(e, ReceivedMessage)]
        assert got == list(range(50))


@settings(max_examples=300)
@given(st.binary(max_size=400), st.integers(1, 50))
def test_parser_never_raises(data, chunk):
    for e in parse(data, chunk):
        assert isinstance(e, ReceivedMessage | XbusIssue)


@given(st.binary(max_size=300))
def test_decoders_raise_only_protocol_error(data):
    for fn in (decode_message, decode_mtdata2, decode_output_configuration):
        try:
            fn(data)
        except ProtocolError:
            pass
