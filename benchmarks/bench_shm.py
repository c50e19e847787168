"""Shared memory and platform loop: costs as ratios against baselines measured in the run.

1. Sequence-locked record read/write of the ``epos`` block (1.7 kB) vs a plain numpy copy
   of the same bytes (the lock's overhead).
2. The control loop ``read -> write -> step`` through the whole emulated platform
   (lockstep, separate processes, CAN frames, ptys) vs the same loop on the in-process
   virtual robot: period p50/p99 and jitter p99 (|period - median|), optionally with the
   other core busy (``--busy-core``); the platform is the hardware path on a stand-in
   robot (``open_platform``: the stand-in's loopback CAN hub and ptys, the CAN and serial
   server processes), with cycles/s and its period over the in-process robot's.

    .venv/bin/python benchmarks/bench_shm.py [--cycles 250] [--busy-core]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

from aaubot.platform.robotio import PlatformConfig, open_platform
from aaubot.platform.shm.layout import EPOS_DTYPE, Segment
from aaubot.robotio.interface import AmplifierMode
from aaubot.sim.robot import SimConfig, VirtualRobot, position_command


def bench_seqlock(n: int = 20000) -> dict:
    seg = Segment.create(f"bench-{os.getpid()}", replace=True)
    rec = seg.record("epos")
    value = np.zeros(1, EPOS_DTYPE)[0]
    raw = np.frombuffer(seg.buffer, EPOS_DTYPE, count=1, offset=rec.offset + 8)
    t = time.perf_counter()
    for _ in range(n):
        raw.copy()
    t_plain = (time.perf_counter() - t) / n
    t = time.perf_counter()
    for _ in range(n):
        rec.read()
    t_read = (time.perf_counter() - t) / n
    t = time.perf_counter()
    for _ in range(n):
        rec.write(value)
    t_write = (time.perf_counter() - t) / n
    del rec, raw
    seg.close()
    return {"plain_copy_us": t_plain * 1e6, "locked_read_us": t_read * 1e6,
            "locked_write_us": t_write * 1e6, "read_over_plain": t_read / t_plain}


def _loop(io, cycles: int) -> np.ndarray:
    q = np.zeros(19)
    stamps = []
    for _ in range(cycles):
        io.read()
        io.write(position_command(q, AmplifierMode.POSITION))
        io.step()
        stamps.append(time.perf_counter())
    return np.diff(np.array(stamps))


def _stats(periods: np.ndarray) -> dict:
    med = float(np.median(periods))
    return {"period_p50_ms": med * 1e3, "period_p99_ms": float(np.percentile(periods, 99)) * 1e3,
            "jitter_p99_ms": float(np.percentile(np.abs(periods - med), 99)) * 1e3}


def bench_loop(cycles: int) -> dict:
    ref = _stats(_loop(VirtualRobot(SimConfig(seed=0)), cycles))
    out: dict = {"in_process": ref}
    io, handle = open_platform(True, PlatformConfig(seed=0))
    try:
        t0 = time.perf_counter()
        periods = _loop(io, cycles)
        wall = time.perf_counter() - t0
    finally:
        io.close()
        handle.close()
    plat = _stats(periods)
    plat["cycles_per_s"] = cycles / wall
    plat["over_in_process_p50"] = plat["period_p50_ms"] / ref["period_p50_ms"]
    plat["real_time_250hz"] = plat["period_p99_ms"] <= 4.0
    out["platform"] = plat
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cycles", type=int, default=250)
    p.add_argument("--busy-core", action="store_true")
    args = p.parse_args()
    busy = None
    if args.busy_core:
        busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        out = {"seqlock": bench_seqlock(), "loop": bench_loop(args.cycles),
               "busy_core": args.busy_core, "cpus": os.cpu_count()}
    finally:
        if busy is not None:
            busy.kill()
            busy.wait()
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
