"""Push recovery: the largest horizontal impulse on the torso the robot survives.

Bisection on the impulse (N s, applied as a force over ``walk.push_duration_s`` = 0.1 s)
for each scenario; a trial survives when the robot has not fallen (pelvis height / torso
tilt criterion of :mod:`aaubot.walk.truth`) ``--after`` seconds after the push.

Scenarios: ``stand`` (zero pose, push at 2 s), ``walk`` (the ``static-fast`` gait, push
in the middle of the first full step's single support) and ``walk-dynamic`` (the 0.3 m/s
``dynamic`` gait, 4 steps, the same instant), forward (+x) and sideways (+y).

    .venv/bin/python benchmarks/bench_control_push.py                  # ~5 min
    .venv/bin/python benchmarks/bench_control_push.py --strategy B --scenarios stand --dirs x
"""

from __future__ import annotations

import argparse
import json

from aaubot.walk.runner import Push, WalkOptions, plan_reference, run_walk


def survives(gait: str, steps: int, strategy: str, push: Push, after_s: float) -> bool:
    opts = WalkOptions(gait=gait, steps=steps, strategy=strategy, pushes=[push], video=False,
                       progress=False, seconds=push.time_s + after_s)
    return not run_walk(opts).summary["fell"]


def push_time(gait: str, steps: int) -> float:
    """Middle of the first full step's single support of the plan."""
    from aaubot.walk.config import build_tree

    tr, _ = plan_reference(build_tree({}), gait, steps)
    ph = [tr.phase(k) for k in range(tr.n)]
    ssp = [k for k in range(1, tr.n) if not ph[k].is_double_support and ph[k - 1].is_double_support]
    k0 = ssp[1] if len(ssp) > 1 else ssp[0]
    k1 = next(k for k in range(k0, tr.n) if ph[k].is_double_support)
    return 0.5 * (k0 + k1) * tr.period_s


def largest(gait, steps, strategy, t, direction, after_s, hi, iters) -> dict:
    lo_ok, hi_bad = 0.0, None
    x = hi / 2
    trials = []
    for _ in range(iters):
        ok = survives(gait, steps, strategy, Push(x, t, direction), after_s)
        trials.append((x, ok))
        if ok:
            lo_ok = x
            x = x * 2 if hi_bad is None else 0.5 * (x + hi_bad)
        else:
            hi_bad = x
            x = 0.5 * (lo_ok + x)
    return {"largest_survived_n_s": lo_ok, "smallest_fell_n_s": hi_bad, "trials": trials}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--strategy", default="B")
    ap.add_argument("--scenarios", default="stand,walk,walk-dynamic")
    ap.add_argument("--dirs", default="x,y")
    ap.add_argument("--after", type=float, default=3.0)
    ap.add_argument("--start", type=float, default=40.0, help="first guess x 2 (N s)")
    ap.add_argument("--iters", type=int, default=7)
    args = ap.parse_args()
    out = []
    for sc in args.scenarios.split(","):
        gait, steps = {"stand": ("stand", 0), "walk": ("static-fast", 2),
                       "walk-dynamic": ("dynamic", 4)}[sc]
        t = 2.0 if sc == "stand" else push_time(gait, steps)
        for d in args.dirs.split(","):
            deg = {"x": 0.0, "y": 90.0, "-x": 180.0, "-y": -90.0}[d]
            r = largest(gait, steps, args.strategy, t, deg, args.after, args.start, args.iters)
            r.update({"scenario": sc, "direction": d, "push_time_s": t,
                      "strategy": args.strategy})
            out.append(r)
            print(json.dumps(r), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
