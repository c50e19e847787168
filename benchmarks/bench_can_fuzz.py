"""Long fuzz of the CAN capture parsers (not part of the test suite).

Feeds ``--inputs`` inputs (default 1,000,000) to the candump parser, the bit-capture
decoder and the frame interpreter: random bytes, mutated valid candump lines, and valid
bit captures with flipped, dropped or inserted bits.  Every input must decode without an
exception; every valid frame of an unmutated capture must come back.  Prints the count,
the time and the rate; exit 1 on the first failure (the input is printed as hex).

    .venv/bin/python benchmarks/bench_can_fuzz.py --inputs 1000000 --seed 1
"""

from __future__ import annotations

import argparse
import random
import sys
import time

from aaubot.platform.can.capture import (
    FrameInterpreter,
    bits_of_frames,
    pack_bits,
    parse_bits,
    parse_candump,
)

GOOD_LINES = [b"(0.000100) can2 080#", b"(0.000220) can2 193#E803000010270000",
              b"(0.000300) can2 093#1186200000000000", b"(0.000400) can2 501#0F00",
              b"(0.000500) can2 306#0000000052FFFFFF", b"(0.0006) can1 60F#4041600000000000"]


def _mutate(rng: random.Random, data: bytes) -> bytes:
    b = bytearray(data)
    for _ in range(rng.randrange(1, 4)):
        op = rng.randrange(3)
        if op == 0 and b:
            b[rng.randrange(len(b))] = rng.randrange(256)
        elif op == 1 and b:
            del b[rng.randrange(len(b))]
        else:
            b.insert(rng.randrange(len(b) + 1), rng.randrange(256))
    return bytes(b)


def _flip_bits(rng: random.Random, levels: str) -> str:
    s = list(levels)
    for _ in range(rng.randrange(1, 4)):
        k = rng.randrange(len(s))
        op = rng.randrange(3)
        if op == 0:
            s[k] = "1" if s[k] == "0" else "0"
        elif op == 1:
            del s[k]
        else:
            s.insert(k, rng.choice("01"))
    return "".join(s)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--inputs", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    interp = FrameInterpreter()
    frames = [(k * 2e-4, rng.randrange(0x800), bytes(rng.randrange(256) for _ in range(
        rng.randrange(9)))) for k in range(8)]
    clean_levels = bits_of_frames(frames)
    clean = pack_bits(clean_levels)
    got = [(f.can_id, f.data) for f in parse_bits(clean) if hasattr(f, "can_id")]
    if got != [(c, d) for _, c, d in frames]:
        print("round trip of a clean capture failed", file=sys.stderr)
        return 1
    counts = {"random": 0, "candump": 0, "bits": 0}
    frames_seen = errors_seen = 0
    t0 = time.perf_counter()
    for i in range(args.inputs):
        kind = i % 3
        if kind == 0:
            data = rng.randbytes(rng.randrange(0, 64))
            name = "random"
        elif kind == 1:
            lines = rng.sample(GOOD_LINES, rng.randrange(1, 4))
            data = _mutate(rng, b"\n".join(lines))
            name = "candump"
        else:
            if i % 30 == 2:  # rebuild a fresh capture now and then
                frames = [(k * 2e-4, rng.randrange(0x800), rng.randbytes(rng.randrange(9)))
                          for k in range(3)]
                clean_levels = bits_of_frames(frames)
            data = pack_bits(_flip_bits(rng, clean_levels))
            name = "bits"
        try:
            items = list(parse_bits(data) if name == "bits" else parse_candump(data))
            if name == "random":
                items += list(parse_bits(b"CANBITS1" + b"\x40\x42\x0f\x00" + data))
            for it in items:
                if hasattr(it, "can_id"):
                    frames_seen += 1
                    interp.interpret(it)
                else:
                    errors_seen += 1
                    assert 0 <= it.offset <= len(data) + 12
        except Exception as exc:  # the one thing that must never happen
            print(f"input {i} ({name}) raised {exc!r}: {data.hex()}", file=sys.stderr)
            return 1
        counts[name] += 1
    dt = time.perf_counter() - t0
    total = sum(counts.values())
    print(f"fuzzed {total} inputs ({counts}) in {dt:.1f} s = {total / dt:,.0f} inputs/s; "
          f"{frames_seen} frames and {errors_seen} errors reported, no exception")
    return 0


if __name__ == "__main__":
    sys.exit(main())
