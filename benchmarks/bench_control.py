"""Control tick compute time and closed-loop real-time factor (issue 6 performance goals).

Two measurements, each in one process and interleaved so that the machine's load hits
both sides alike:

1. **Tick compute time**: the strategy's observers + controllers + supervisor on recorded
   snapshots of the virtual robot (replayed, so the simulator's cost is not in it),
   ``--repeats`` times; p50 / p99 / max against the control period (4 ms; the seed allowed
   2.0 ms for its Simulink model, the goal is p99 <= 0.2 ms).  The minimum over repeats of
   each percentile is reported as well, and the percentiles of every tick's median over the
   repeats (the work a tick needs, without the random interruptions of a shared machine).
2. **Closed-loop real-time factor**: simulated time / wall time of the full loop (read,
   control, write, step) against the bare simulator (step only, hold command) over the same
   number of ticks; the ratio is the controller's share of the simulation budget.

    .venv/bin/python benchmarks/bench_control.py                 # ~30 s
    .venv/bin/python benchmarks/bench_control.py --ticks 5000 --repeats 10 --json
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def _setup(strategy: str, ticks: int):
    from aaubot.control.reference import weight_shift
    from aaubot.control.supervisor import Supervisor, SupervisorConfig
    from aaubot.sim.robot import VirtualRobot
    from aaubot.walk.config import build_tree, sim_config
    from aaubot.walk.runner import make_controller

    tree = build_tree({})
    period = float(tree["control"]["loop"]["period_s"])
    tr = weight_shift(shift_m=0.04, seconds=max(2.0, ticks * period), ramp_s=1.0,
                      period_s=period)
    cfg, _ = sim_config(tree)
    ctl = make_controller(strategy, tree, tr.q_rad[0])
    sup = Supervisor(SupervisorConfig.from_dict(tree["control"]["supervisor"]))
    return tree, tr, cfg, ctl, sup, VirtualRobot


def tick_times(strategy: str, ticks: int, repeats: int) -> dict:
    tree, tr, cfg, ctl, sup, VirtualRobot = _setup(strategy, ticks)
    robot = VirtualRobot(cfg, tr.q_rad[0])
    ctl.reset(tr)
    sup.reset()
    snaps = []
    for k in range(ticks):  # record
        s = robot.read()
        snaps.append(s)
        p = ctl.update(s, tr.sample(k))
        robot.write(sup.filter(s, p.mode, p.position_rad, p.velocity_rad_s, p.current_a))
        robot.step()
    per = []
    for _ in range(repeats):  # replay
        ctl.reset(tr)
        sup.reset()
        t = np.empty(ticks)
        for k, s in enumerate(snaps):
            t0 = time.perf_counter()
            p = ctl.update(s, tr.sample(k))
            sup.filter(s, p.mode, p.position_rad, p.velocity_rad_s, p.current_a)
            t[k] = time.perf_counter() - t0
        per.append(t * 1e3)
    allt = np.concatenate(per)
    med = np.median(np.array(per), axis=0)  # each tick's median over the repeats
    period_ms = float(tree["control"]["loop"]["period_s"]) * 1e3
    return {
        "strategy": strategy, "ticks": ticks, "repeats": repeats, "period_ms": period_ms,
        "p50_ms": float(np.percentile(allt, 50)), "p99_ms": float(np.percentile(allt, 99)),
        "max_ms": float(allt.max()),
        "best_repeat_p50_ms": float(min(np.percentile(t, 50) for t in per)),
        "best_repeat_p99_ms": float(min(np.percentile(t, 99) for t in per)),
        "tick_median_p50_ms": float(np.percentile(med, 50)),
        "tick_median_p99_ms": float(np.percentile(med, 99)),
        "p99_over_period": float(np.percentile(allt, 99)) / period_ms,
        "seed_budget_ms": 2.0, "goal_p99_ms": 0.2,
    }


def real_time_factors(strategy: str, ticks: int) -> dict:
    from aaubot.control.loop import ControlLoop
    from aaubot.sim.robot import position_command

    tree, tr, cfg, ctl, sup, VirtualRobot = _setup(strategy, ticks)
    period = cfg.control_period_s
    bare = VirtualRobot(cfg, tr.q_rad[0])
    bare.write(position_command(tr.q_rad[0]))
    robot = VirtualRobot(cfg, tr.q_rad[0])
    loop = ControlLoop(robot, ctl, sup, tr)
    loop.reset()
    wall_bare = wall_loop = 0.0
    chunk = 250
    done = 0
    while done < ticks:  # interleave chunks of both
        n = min(chunk, ticks - done)
        t0 = time.perf_counter()
        for _ in range(n):
            bare.step()
        t1 = time.perf_counter()
        loop.run(ticks=n)
        t2 = time.perf_counter()
        wall_bare += t1 - t0
        wall_loop += t2 - t1
        done += n
    sim_s = ticks * period
    return {"bare_sim_rtf": sim_s / wall_bare, "closed_loop_rtf": sim_s / wall_loop,
            "closed_over_bare": wall_bare / wall_loop, "tripped": sup.tripped}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ticks", type=int, default=1500)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--strategies", default="B,A")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    out = []
    for s in args.strategies.split(","):
        r = tick_times(s.strip(), args.ticks, args.repeats)
        r.update(real_time_factors(s.strip(), args.ticks))
        out.append(r)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for r in out:
            print(f"strategy {r['strategy']}: tick p50 {r['p50_ms']:.3f} ms, p99 "
                  f"{r['p99_ms']:.3f} ms (per-tick median over repeats: p50 "
                  f"{r['tick_median_p50_ms']:.3f}, p99 {r['tick_median_p99_ms']:.3f}), max "
                  f"{r['max_ms']:.3f} ms of a "
                  f"{r['period_ms']:.0f} ms period; real-time factor closed loop "
                  f"{r['closed_loop_rtf']:.2f} vs bare simulator {r['bare_sim_rtf']:.2f} "
                  f"(x{r['closed_over_bare']:.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
