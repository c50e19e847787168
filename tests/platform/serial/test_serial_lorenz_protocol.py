"""Lorenz telegrams, stuffing and the SOSM stream parser (seed 4.7)."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aaubot.errors import ProtocolError
from aaubot.platform.serial.lorenz import (
    STX,
    LorenzCommand,
    LorenzStreamParser,
    ReceivedTelegram,
    SosmChannels,
    SosmFrame,
    SosmRate,
    StreamIssue,
    StreamIssueKind,
    SyncAcquired,
    Telegram,
    checksums,
    decode_sosm_frame,
    encode_sosm_frame,
    parse_sosm_start_parameters,
    sosm_start_parameters,
    stuff,
    unstuff,
)


def frames(events):
    return [e for e in events if isinstance(e, SosmFrame)]


def issues(events, kind=None):
    return [e for e in events if isinstance(e, StreamIssue) and (kind is None or e.kind is kind)]


def parse_all(data: bytes, chunk: int | None = None, **kw) -> list:
    p = LorenzStreamParser(**kw)
    out = []
    if chunk is None:
        out += p.feed(data)
    else:
        for k in range(0, len(data), chunk):
            out += p.feed(data[k:k + chunk])
    return out + p.finish()


def noise_stream(n: int, start_counter: int = 0, seed: int = 0) -> tuple[bytes, list]:
    """n frames of seeded random values (counter start_counter, +1 each)."""
    rng = random.Random(seed)
    values = [(rng.randint(-32768, 32767), rng.randint(-32768, 32767), (start_counter + k) & 0xFF)
              for k in range(n)]
    return b"".join(encode_sosm_frame(*v) for v in values), values


# ------------------------------------------------------------------------------ checksums


def test_checksum_vector_by_hand():
    # payload 40 01 FF 00 (hello to address 1 from the host, no parameters)
    # sums:     40, 41, 140->40, 40           -> checksum 0x40
    # weighted: 40, 40+41=81, 81+40=C1, C1+40=101 -> carry added back: 102 -> 0x02
    assert checksums(bytes([0x40, 0x01, 0xFF, 0x00])) == (0x40, 0x02)
    encoded = Telegram(LorenzCommand.HELLO, 0x01, 0xFF).encode()
    # the weighted checksum 0x02 is doubled, the leading STX is not
    assert encoded == bytes([0x02, 0x40, 0x01, 0xFF, 0x00, 0x40, 0x02, 0x02])


def test_checksum_is_sum_and_sum_of_sums():
    payload = bytes([0x5A, 0x04, 0xFF, 0x05, 0x03, 0x04, 0x00, 0x00, 0x43])
    s = w = 0
    for b in payload:
        s = (s + b) % 256
        w += s
        while w > 255:  # end-around carry
            w = (w & 0xFF) + (w >> 8)
    assert checksums(payload) == (s, w)


def test_sosm_start_parameters_seed_settings():
    # seed 4.7.2: 1250 S/s, endless, channels A and B; rate code 5000/1250 = 4
    params = sosm_start_parameters(SosmRate.S_1250, 0, SosmChannels.BOTH)
    assert params == bytes([3, 4, 0, 0, ord("C")])
    assert parse_sosm_start_parameters(params) == (SosmRate.S_1250, 0, SosmChannels.BOTH)
    with pytest.raises(ProtocolError):
        parse_sosm_start_parameters(bytes([3, 7, 0, 0, ord("C")]))  # 7 is no rate code


@given(st.integers(0, 255).filter(lambda c: c != STX), st.integers(0, 255), st.integers(0, 255),
       st.binary(max_size=255))
def test_telegram_round_trip(command, to, frm, params):
    t = Telegram(command, to, frm, params)
    encoded = t.encode()
    assert Telegram.decode(encoded) == t
    # after the STX every 0x02 comes in pairs
    body = encoded[1:]
    assert body.replace(b"\x02\x02", b"").count(b"\x02") == 0


def test_telegram_decode_errors_name_the_fault():
    good = Telegram(LorenzCommand.ACK, 0xFF, 4).encode()
    bad = good[:-1] + bytes([good[-1] ^ 0x01])
    with pytest.raises(ProtocolError, match="checksums"):
        Telegram.decode(bad)
    with pytest.raises(ProtocolError, match="STX"):
        Telegram.decode(good[1:])
    with pytest.raises(ProtocolError, match="short"):
        Telegram.decode(good[:4])
    with pytest.raises(ProtocolError, match="lone 0x02"):
        Telegram.decode(bytes([0x02, 0x40, 0x02, 0x41]))


@given(st.binary(max_size=200))
def test_stuff_round_trip(data):
    assert unstuff(stuff(data)) == data
    assert len(stuff(data)) == len(data) + data.count(b"\x02")


def test_sosm_frame_doubles_stx():
    encoded = encode_sosm_frame(0x0202, -1, 2)
    assert encoded == bytes([2, 2, 2, 2, 0xFF, 0xFF, 2, 2])
    assert decode_sosm_frame(unstuff(encoded)) == (0x0202, -1, 2)


# ------------------------------------------------------------------------------- parser


def test_sync_declared_on_the_third_counter():
    # start just before a counter byte: counter c, frame c+1, frame c+2 = 11 bytes (seed 4.7.2)
    stream = b"".join(encode_sosm_frame(1000, -1000, c) for c in range(10, 14))
    start = 4  # the counter byte of frame 10
    p = LorenzStreamParser()
    events = []
    for k, b in enumerate(stream[start:start + 11]):
        events += p.feed(bytes([b]))
        if k < 10:
            assert not frames(events), f"frame emitted after only {k + 1} bytes"
    assert [f.counter for f in frames(events)] == [11, 12]
    # the lone counter byte of the partial frame is dropped, then sync is declared
    assert issues(events, StreamIssueKind.GARBAGE)[0].length == 1
    assert isinstance([e for e in events if not isinstance(e, StreamIssue)][0], SyncAcquired)


def test_frames_recovered_exactly_from_a_clean_stream():
    data, values = noise_stream(600, start_counter=250, seed=3)
    for chunk in (None, 1, 7, 64):
        got = frames(parse_all(data, chunk))
        assert [(f.channel_a, f.channel_b, f.counter) for f in got] == values
        assert issues(parse_all(data, chunk)) == []


def test_offsets_point_into_the_raw_stream():
    data, values = noise_stream(40, seed=4)
    for f in frames(parse_all(data)):
        length = len(encode_sosm_frame(f.channel_a, f.channel_b, f.counter))
        assert data[f.offset:f.offset + length] == encode_sosm_frame(f.channel_a, f.channel_b,
                                                                     f.counter)


def test_stuffed_bytes_split_across_reads():
    values = [(0x0202, 0x0202, c) for c in range(0, 30)]  # many doubled 0x02
    data = b"".join(encode_sosm_frame(*v) for v in values)
    for chunk in (1, 2, 3):
        got = frames(parse_all(data, chunk))
        assert [(f.channel_a, f.channel_b, f.counter) for f in got] == values


def test_garbage_before_the_stream_is_reported_with_offset():
    garbage = bytes([0xAA]) * 23
    data, values = noise_stream(20, seed=5)
    events = parse_all(garbage + data)
    got = frames(events)
    assert [(f.channel_a, f.channel_b, f.counter) for f in got] == values
    g = issues(events, StreamIssueKind.GARBAGE)
    assert len(g) == 1 and g[0].offset == 0 and g[0].length == len(garbage)


def test_counter_gap_lost_frame_is_counted_and_stream_resumes():
    data, values = noise_stream(40, seed=6)
    encoded = [encode_sosm_frame(*v) for v in values]
    del encoded[20]                                   # frame with counter 20 is lost
    events = parse_all(b"".join(encoded))
    assert [f.counter for f in frames(events)] == [v[2] for v in values if v[2] != 20]
    gaps = issues(events, StreamIssueKind.COUNTER_GAP)
    assert [g.length for g in gaps] == [1]
    assert len(issues(events, StreamIssueKind.SYNC_LOST)) == 1


def test_dropped_byte_loses_sync_then_resyncs():
    data, values = noise_stream(60, seed=7)
    broken = data[:101] + data[102:]                  # one byte vanishes mid-stream
    events = parse_all(broken)
    got = frames(events)
    assert issues(events, StreamIssueKind.SYNC_LOST)
    # every frame emitted is a true frame, and the stream's end is recovered
    assert {(f.channel_a, f.channel_b, f.counter) for f in got} <= set(values)
    assert got[-1].counter == values[-1][2]
    assert len(got) >= len(values) - 4   # the broken frame and the 3-counter re-sync


def test_buffer_overgrowth_is_flushed_and_newest_frames_kept():
    data, values = noise_stream(200, seed=8)
    p = LorenzStreamParser(max_backlog_bytes=128)
    events = p.feed(data) + p.finish()
    flushed = issues(events, StreamIssueKind.BUFFER_FLUSHED)
    assert len(flushed) == 1 and flushed[0].offset == 0
    got = frames(events)
    assert got[-1].counter == values[-1][2]           # the newest frame survives
    assert len(got) <= 64 // 5                        # only the kept half (64 bytes) is parsed
    assert {(f.channel_a, f.channel_b, f.counter) for f in got} <= set(values)


def test_truncated_frame_at_end_is_reported():
    data, values = noise_stream(10, seed=9)
    last = encode_sosm_frame(1, 2, 10)
    events = parse_all(data + last[:3])
    t = issues(events, StreamIssueKind.TRUNCATED)
    assert len(t) == 1 and t[0].offset == len(data)
    assert len(frames(events)) == 10


def test_telegrams_and_stream_share_the_line():
    hello = Telegram(LorenzCommand.HELLO, 0xFF, 7, bytes([7])).encode()
    ack = Telegram(LorenzCommand.ACK, 0xFF, 7).encode()
    data, values = noise_stream(30, seed=10)
    events = parse_all(hello + ack + data)
    tgs = [e for e in events if isinstance(e, ReceivedTelegram)]
    assert [t.telegram.command for t in tgs] == [LorenzCommand.HELLO, LorenzCommand.ACK]
    assert [t.offset for t in tgs] == [0, len(hello)]
    assert tgs[0].telegram.parameters == bytes([7])   # SW ID 7 (Table 4.1)
    assert len(frames(events)) == 30


def test_wrong_checksum_telegram_reported_next_one_parsed():
    good = Telegram(LorenzCommand.ACK, 0xFF, 5).encode()
    bad = bytearray(Telegram(LorenzCommand.HELLO, 0xFF, 5, bytes([5])).encode())
    bad[-1] ^= 0x10
    events = parse_all(bytes(bad) + good)
    assert issues(events, StreamIssueKind.BAD_TELEGRAM)[0].offset == 0
    tgs = [e for e in events if isinstance(e, ReceivedTelegram)]
    assert len(tgs) == 1 and tgs[0].offset == len(bad)


def test_counting_data_byte_does_not_win_the_sync():
    # channel B first rises by exactly one count per frame for 6 frames (a slow signal):
    # its low byte counts like the sync counter, one byte earlier, and the seed's
    # first-match rule would lock onto it; then noise breaks that run.
    rng = random.Random(12)
    values = [(1000 + 7 * (k % 3), 300 + k if k < 6 else 300 + rng.randint(-50, 50),
               (k + 40) & 0xFF) for k in range(40)]
    data = b"".join(encode_sosm_frame(*v) for v in values)
    got = frames(parse_all(data, 4))
    assert [(f.channel_a, f.channel_b, f.counter) for f in got] == values


# --------------------------------------------------------------------------------- fuzz


@settings(max_examples=300)
@given(st.binary(max_size=300), st.integers(1, 40))
def test_parser_never_raises_on_arbitrary_bytes(data, chunk):
    events = parse_all(data, chunk)
    for e in events:
        assert isinstance(e, SosmFrame | ReceivedTelegram | StreamIssue | SyncAcquired)


@settings(max_examples=200)
@given(st.binary(max_size=120), st.binary(max_size=120), st.integers(1, 20))
def test_frames_survive_surrounding_garbage(prefix, suffix, chunk):
    data, values = noise_stream(40, seed=11)
    got = frames(parse_all(prefix + data + suffix, chunk, max_backlog_bytes=None))
    true = set(values)
    emitted = [(f.channel_a, f.channel_b, f.counter) for f in got]
    # garbage may cost a few frames at the edges, and a garbage byte run may fake frames
    # only before the real stream starts; the middle of the stream is always recovered
    middle = values[8:-8]
    assert all(v in emitted for v in middle)
    assert [v for v in emitted if v in true] == [v for v in values if v in emitted]


@given(st.binary(max_size=300))
def test_decoders_raise_only_protocol_error(data):
    for fn in (Telegram.decode, unstuff, decode_sosm_frame, parse_sosm_start_parameters):
        try:
            fn(data)
        except ProtocolError:
            pass
