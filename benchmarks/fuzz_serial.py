"""Long fuzz of every serial parser (Lorenz telegrams/SOSM, Xsens Xbus/MTData2).

Each input is either random bytes or a valid capture with 1-4 mutations (bit flips,
inserted, deleted, duplicated bytes, truncation); every input goes through all parsers.
The documented failure of the one-shot decoders is :class:`ProtocolError`; the stream
parsers must never raise and must report offsets inside the input.  Anything else is
counted as a failure and printed.

    .venv/bin/python benchmarks/fuzz_serial.py                 # 100k inputs (~15 s)
    .venv/bin/python benchmarks/fuzz_serial.py --inputs 1000000
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import time

from aaubot.errors import ProtocolError
from aaubot.platform.serial.lorenz import (
    LorenzCommand,
    LorenzStreamParser,
    ReceivedTelegram,
    SosmFrame,
    StreamIssue,
    SyncAcquired,
    Telegram,
    decode_sosm_frame,
    encode_sosm_frame,
    parse_sosm_start_parameters,
    sosm_start_parameters,
    unstuff,
)
from aaubot.platform.serial.xsens import (
    MtData2,
    ReceivedMessage,
    XbusIssue,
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


def seeds(rng: random.Random) -> list[bytes]:
    """Valid captures the mutations start from."""
    lorenz = (Telegram(LorenzCommand.HELLO, 0xFF, 7, bytes([7])).encode()
              + Telegram(LorenzCommand.ACK, 0xFF, 7).encode()
              + b"".join(encode_sosm_frame(rng.randint(-32768, 32767), 0x0202, k & 0xFF)
                         for k in range(6)))
    start = Telegram(LorenzCommand.GOTO_SPECIAL_MODE, 4, 0xFF, sosm_start_parameters()).encode()
    sample = MtData2(packet_counter=7, sample_time_fine=1234, quaternion_wxyz=(1.0, 0, 0, 0),
                     rate_of_turn_rad_s=(0.1, 0.2, 0.3), acceleration_m_s2=(0, 0, 9.81))
    xsens = encode_message(XsensMid.MTDATA2, encode_mtdata2(sample)) * 2
    config = encode_message(XsensMid.SET_OUTPUT_CONFIGURATION,
                            encode_output_configuration(default_output_configuration()))
    return [lorenz, start, xsens, config, encode_mtdata2(sample), sosm_start_parameters()]


def mutate(data: bytes, rng: random.Random) -> bytes:
    b = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        op = rng.randrange(5)
        if op == 0 and b:
            i = rng.randrange(len(b))
            b[i] ^= 1 << rng.randrange(8)
        elif op == 1:
            b.insert(rng.randint(0, len(b)), rng.choice((0x02, 0xFA, 0xFF, rng.randrange(256))))
        elif op == 2 and b:
            del b[rng.randrange(len(b))]
        elif op == 3 and b:
            i = rng.randrange(len(b))
            b[i:i] = b[i:i + rng.randint(1, 8)]
        elif op == 4 and b:
            del b[rng.randint(0, len(b)):]
    return bytes(b)


def feed_in_pieces(parser, data: bytes, rng: random.Random) -> list:
    events = []
    i = 0
    while i < len(data):
        n = rng.randint(1, 16)
        events += parser.feed(data[i:i + n])
        i += n
    return events + parser.finish()


def check_offsets(events, n: int, kinds) -> None:
    for e in events:
        if not isinstance(e, kinds):
            raise AssertionError(f"unexpected event {e!r}")
        offset = getattr(e, "offset", None)
        if offset is not None and not 0 <= offset < max(n, 1):
            raise AssertionError(f"offset {offset} outside input of {n} bytes: {e!r}")


TARGETS = {
    "lorenz_stream": lambda d, r: check_offsets(
        feed_in_pieces(LorenzStreamParser(max_backlog_bytes=r.choice((None, 64, 4096))), d, r),
        len(d), (SosmFrame, ReceivedTelegram, StreamIssue, SyncAcquired)),
    "xbus_stream": lambda d, r: check_offsets(
        feed_in_pieces(XbusParser(max_data_bytes=r.choice((2048, 64))), d, r), len(d),
        (ReceivedMessage, XbusIssue)),
    "telegram_decode": lambda d, r: Telegram.decode(d),
    "unstuff": lambda d, r: unstuff(d),
    "sosm_frame": lambda d, r: decode_sosm_frame(d),
    "sosm_start": lambda d, r: parse_sosm_start_parameters(d),
    "xbus_decode": lambda d, r: decode_message(d),
    "mtdata2": lambda d, r: decode_mtdata2(d),
    "output_config": lambda d, r: decode_output_configuration(d),
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--inputs", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rng = random.Random(args.seed)
    base = seeds(rng)
    calls = dict.fromkeys(TARGETS, 0)
    protocol_errors = dict.fromkeys(TARGETS, 0)
    failures: list[str] = []
    t0 = time.perf_counter()
    for k in range(args.inputs):
        if k % 2:
            data = rng.randbytes(rng.randint(0, 48))
        else:
            data = mutate(rng.choice(base), rng)
        for name, fn in TARGETS.items():
            calls[name] += 1
            try:
                fn(data, rng)
            except ProtocolError:
                protocol_errors[name] += 1
            except Exception as exc:  # noqa: BLE001 - the point is to catch anything
                if len(failures) < 20:
                    failures.append(f"{name}: {type(exc).__name__}: {exc} on {data.hex()}")
                else:
                    failures.append("...")
    seconds = time.perf_counter() - t0
    print(json.dumps({"inputs": args.inputs, "seed": args.seed, "seconds": round(seconds, 1),
                      "inputs_per_s": round(args.inputs / seconds),
                      "calls": calls, "protocol_errors": protocol_errors,
                      "unexpected_exceptions": len(failures)}, indent=2))
    for f in failures[:20]:
        print(f, file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
