"""Virtual robot throughput: bare MuJoCo vs the simulator with amplifiers and sensors.

Both run in the same process, on the same model, for the same simulated time, one after
the other (and repeated, best of ``--repeat``):

* ``bare``: ``mj_step`` at 1 ms with constant zero controls (the physics alone);
* ``sim``: :class:`VirtualRobot` standing in profile-position mode: 23 EPOS amplifier
  updates per 1 ms step, plus one sensor read (with noise) and one ground-truth evaluation
  per 4 ms control period, as a controller would do.

Reported: MuJoCo steps per second of both, the overhead ratio ``bare / sim`` and the
real-time factor of the simulator at the 4 ms control period (simulated / wall time).

Run: .venv/bin/python benchmarks/bench_sim.py [--seconds 2] [--repeat 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import mujoco
import numpy as np

from aaubot.robot.joints import N_JOINTS
from aaubot.sim.robot import SimConfig, VirtualRobot, position_command


def bench_bare(seconds: float) -> float:
    """1 ms MuJoCo steps per wall second, physics only (standing start, zero torque)."""
    robot = VirtualRobot()  # same model and initial state
    m, d = robot.model, robot.data
    n = int(round(seconds / m.opt.timestep))
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(m, d)
    return n / (time.perf_counter() - t0)


def bench_sim(seconds: float, period_s: float = 0.004) -> tuple[float, float]:
    """(1 ms steps per wall second, real-time factor) of the full virtual robot."""
    robot = VirtualRobot(SimConfig(control_period_s=period_s))
    robot.write(position_command(np.zeros(N_JOINTS)))
    periods = int(round(seconds / period_s))
    t0 = time.perf_counter()
    for _ in range(periods):
        robot.step()
        robot.read()
        robot.ground_truth()
    wall = time.perf_counter() - t0
    return robot.steps / wall, seconds / wall


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="simulated time per run, s")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each, best is kept")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    bare = max(bench_bare(args.seconds) for _ in range(args.repeat))
    sims = [bench_sim(args.seconds) for _ in range(args.repeat)]
    sim_sps, rtf = max(sims)
    doc = {"simulated_s_per_run": args.seconds, "repeat": args.repeat,
           "bare_mujoco_steps_per_s": bare, "simulator_steps_per_s": sim_sps,
           "overhead_ratio": bare / sim_sps, "real_time_factor_at_4ms": rtf,
           "bare_real_time_factor": bare * 1e-3}
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        print(f"bare MuJoCo: {bare:,.0f} steps/s (real-time factor {bare * 1e-3:.1f})")
        print(f"simulator:   {sim_sps:,.0f} steps/s (real-time factor {rtf:.2f} at 4 ms)")
        print(f"overhead ratio bare/simulator: {bare / sim_sps:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
