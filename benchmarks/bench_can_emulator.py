"""CPU cost of the emulated CAN platform per frame on the wire (not part of the suite).

The App. I test (:func:`aaubot.platform.can.selftest.run_throughput_test`) in simulated time:
five bit-timed buses, 23 emulated EPOS amplifiers and the real driver in this process, no
threads, so the CPU time is the emulation's own work, free of real-time waits.  Reported per
plan and rate: frames on the wire, CPU seconds per simulated second (above 1: the
emulation cannot keep up in real time on one core), CPU microseconds per frame, and, as the
load-independent figure, that cost as a ratio to a fixed pure-Python reference workload
timed in the same run (CPU time on a shared machine stretches with the other processes;
the ratio much less).

    PYTHONPATH=src .venv/bin/python benchmarks/bench_can_emulator.py [--seconds 2] [--json]

Run it with another tree on ``PYTHONPATH`` (e.g. a checkout of an older commit) to compare
two versions in the same way.
"""

from __future__ import annotations

import argparse
import json
import sys
import time


def reference_us() -> float:
    """CPU microseconds of a fixed small pure-Python workload (calls, dicts, tuples)."""
    def f(d: dict, k: int) -> int:
        return d.get(k, 0) + 1

    best = float("inf")
    for _ in range(5):
        t0 = time.process_time()
        d: dict[int, int] = {}
        for k in range(20_000):
            d[k & 63] = f(d, k & 63)
        best = min(best, time.process_time() - t0)
    return best * 1e6


def measure(plan_name: str, rate_hz: float, seconds: float) -> dict:
    from aaubot.platform.can.epos_driver import DriverConfig
    from aaubot.platform.can.plan import PdoPlan
    from aaubot.platform.can.selftest import EmulatedCanPlatform, run_throughput_test

    plan = PdoPlan.preset(plan_name)
    t0 = time.process_time()
    platform = EmulatedCanPlatform(plan, rate_hz, realtime=False, driver_config=DriverConfig(
        plan=plan, rate_hz=rate_hz, watchdog_cycles=0))
    build_s = time.process_time() - t0
    try:
        platform.bring_up()
        frames0 = sum(b.stats.frames for b in platform.system.buses.values())
        t1 = time.process_time()
        result = run_throughput_test(platform, int(round(seconds * rate_hz)))
        cpu_s = time.process_time() - t1
        frames = sum(b.stats.frames for b in platform.system.buses.values()) - frames0
    finally:
        platform.close()
    return {"plan": plan_name, "rate_hz": rate_hz, "simulated_s": seconds, "frames": frames,
            "lost_samples": result.lost_samples, "samples": result.samples,
            "build_cpu_s": round(build_s, 3), "cpu_s": round(cpu_s, 3),
            "cpu_per_simulated_s": round(cpu_s / seconds, 3),
            "cpu_us_per_frame": round(1e6 * cpu_s / max(frames, 1), 2)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per run")
    ap.add_argument("--runs", default="seed:250,all:500", help="plan:rate_hz,...")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rows = []
    for spec in args.runs.split(","):
        name, rate = spec.split(":")
        ref_before = reference_us()
        row = measure(name, float(rate), args.seconds)
        ref = min(ref_before, reference_us())
        row["reference_us"] = round(ref, 1)
        row["frame_cost_in_references"] = round(row["cpu_us_per_frame"] / ref, 4)
        with open("/proc/loadavg") as fh:
            row["loadavg_1min"] = float(fh.read().split()[0])
        rows.append(row)
        if not args.json:
            print(" ".join(f"{k}={v}" for k, v in row.items()), flush=True)
    if args.json:
        json.dump(rows, sys.stdout, indent=1)
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
