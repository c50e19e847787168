"""CAN throughput test of seed App. I at 100, 200, 250 and 500 Hz (not part of the suite).

For each rate and PDO plan: lost samples in simulated time (exact bus physics,
deterministic) and in real time in-process (loop period and jitter p99 on this machine);
optionally the multi-process hub run.  The loop timing is compared with a baseline measured
in the same run: a bare ``time.sleep`` loop at the same rate doing no CAN work.

    .venv/bin/python benchmarks/bench_can_throughput.py --seconds 2 [--busy-core] [--hub]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from aaubot.platform.can.plan import PdoPlan
from aaubot.platform.can.selftest import BusyCore, selftest


def bare_loop(rate_hz: float, seconds: float) -> tuple[float, float]:
    """p99 period and jitter (ms) of a sleep-only loop at ``rate_hz``."""
    period = 1.0 / rate_hz
    t0 = time.monotonic() + 0.01
    stamps = []
    for k in range(int(seconds * rate_hz)):
        wait = t0 + k * period - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        stamps.append(time.monotonic())
    d = np.diff(stamps)
    return float(np.percentile(d, 99) * 1e3), float(np.percentile(abs(d - period), 99) * 1e3)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="per real-time run")
    ap.add_argument("--sim-seconds", type=float, default=4.0, help="per simulated-time run")
    ap.add_argument("--rates", default="100,200,250,500")
    ap.add_argument("--plans", default="seed,all,position_velocity")
    ap.add_argument("--busy-core", action="store_true")
    ap.add_argument("--hub", action="store_true", help="also run the multi-process hub")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rows = []
    for rate in [float(r) for r in args.rates.split(",")]:
        with BusyCore(args.busy_core):
            base_p, base_j = bare_loop(rate, min(args.seconds, 1.0))
        for name in args.plans.split(","):
            plan = PdoPlan.preset(name)
            sim = selftest(args.sim_seconds, rate, plan, realtime=False, watchdog_cycles=0)
            rt = selftest(args.seconds, rate, plan, realtime=True, busy_core=args.busy_core,
                          watchdog_cycles=0)
            row = {"rate_hz": rate, "plan": name,
                   "budget_max_rate_hz": round(plan.max_rate_hz(), 1),
                   "worst_occupancy": max(b.occupancy_fraction for b in plan.budget(rate)),
                   "sim_lost_fraction": sim["lost_samples_fraction"],
                   "sim_left_arm_repeated": sim["left_arm_repeated_fraction"],
                   "rt_lost_fraction": rt["lost_samples_fraction"],
                   "rt_period_p99_ms": rt["loop_period_p99_ms"],
                   "rt_jitter_p99_ms": rt["loop_jitter_p99_ms"],
                   "rt_overruns": rt["overrun_cycles"],
                   "rt_emulation_lag_p99_ms": rt["emulation_lag_p99_ms"],
                   "bare_loop_jitter_p99_ms": base_j,
                   "jitter_ratio_to_bare_loop": (rt["loop_jitter_p99_ms"] / base_j
                                                 if base_j > 0 else None),
                   "faults": len(rt["faults"])}
            if args.hub:
                hub = selftest(args.seconds, rate, plan, realtime=True, transport="hub",
                               busy_core=args.busy_core, watchdog_cycles=0)
                row.update(hub_lost_fraction=hub["lost_samples_fraction"],
                           hub_jitter_p99_ms=hub["loop_jitter_p99_ms"],
                           hub_delivery_latency_p99_ms=hub["delivery_latency_p99_ms"],
                           hub_faults=len(hub["faults"]))
            rows.append(row)
            if not args.json:
                print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                               for k, v in row.items()), flush=True)
    if args.json:
        json.dump(rows, sys.stdout, indent=1)
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
