"""Gait evaluator throughput: vectorised (samples x candidates) against a straightforward
per-sample loop on the same candidates, in the same run; optionally the full sweep time.

    .venv/bin/python benchmarks/bench_gait.py                 # quick (~1 min)
    .venv/bin/python benchmarks/bench_gait.py --sweep 50000 --jobs 2   # issue-5 figure

The loop baseline is what one writes first: per candidate and per sample, sample the task
plan at one time, one IK call, Pinocchio's CoM, a convex hull of the support feet and the
margin (kinematics.support), limit checks; joint velocities by differences afterwards.
Both paths must agree on the margins (checked) so the speed-up compares equal work.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from aaubot.gait.params import load_preset
from aaubot.gait.plan import build_task
from aaubot.gait.sweep import candidate_values, evaluate_batch, run_sweep
from aaubot.kinematics.ik import InverseKinematics
from aaubot.kinematics.model import RobotModel
from aaubot.kinematics.support import stability_margin, support_polygon


def loop_evaluate(params, values: dict, c: int, steps: int) -> dict:
    """One candidate, sample by sample."""
    p = params.with_values(**{k: float(v[c]) for k, v in values.items()})
    plan = build_task(p, steps)
    t = plan.sample_times(per_step=p.eval_samples_per_step, step_time_s=p.step_time_s)
    ik = InverseKinematics()
    robot = RobotModel()
    margins, qs = [], []
    for ti in t:
        s = plan.sample(np.array([ti]))
        r = ik.solve(s.pelvis_position_m[0, 0], s.pelvis_rotation[0, 0],
                     s.sole_position_m["right"][0, 0], s.foot_rotation["right"][0, 0],
                     s.sole_position_m["left"][0, 0], s.foot_rotation["left"][0, 0],
                     torso_rotation=s.torso_rotation[0, 0], arms_rad=s.arms_rad[0, 0],
                     check=False)
        q = r.q_rad[0]
        com = robot.com_m(robot.q_pin(q, pin.SE3(s.pelvis_rotation[0, 0],
                                                 s.pelvis_position_m[0, 0])))
        phase = plan.segments[plan.segment_of(np.array([ti]))[0]].phase
        poly = support_polygon(phase, (s.sole_position_m["right"][0, 0],
                                       s.foot_rotation["right"][0, 0]),
                               (s.sole_position_m["left"][0, 0], s.foot_rotation["left"][0, 0]),
                               with_toes=p.with_toes)
        margins.append(float(stability_margin(poly, com[:2])[0]))
        qs.append(q)
    q = np.array(qs)
    qd = np.gradient(q, t, axis=0)
    lim_ok = bool(np.all((q >= ik.lower - 1e-9) & (q <= ik.upper + 1e-9)))
    vel_ok = bool(np.all(np.abs(qd) <= ik.desc.max_velocity_rad_s))
    return {"stability_margin_m": min(margins), "joint_limits_ok": lim_ok,
            "velocity_limits_ok": vel_ok}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="static")
    ap.add_argument("--candidates", type=int, default=400, help="vectorised batch size")
    ap.add_argument("--loop-candidates", type=int, default=3)
    ap.add_argument("--steps", type=int, default=2)
    ap.add_argument("--sweep", type=int, default=0, help="also time a sweep of N candidates")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    params = load_preset(args.preset)
    values = candidate_values(params.sweep_ranges, args.candidates, args.seed)
    evaluate_batch(params, np.arange(2), {k: v[:2] for k, v in values.items()}, args.steps)
    t0 = time.perf_counter()
    rows = evaluate_batch(params, np.arange(args.candidates), values, args.steps)
    t_vec = time.perf_counter() - t0
    t0 = time.perf_counter()
    loop = [loop_evaluate(params, values, c, args.steps) for c in range(args.loop_candidates)]
    t_loop = time.perf_counter() - t0
    diff = max(abs(a["stability_margin_m"] - b["stability_margin_m"])
               for a, b in zip(loop, rows, strict=False))
    same_flags = all(a["joint_limits_ok"] == b["joint_limits_ok"]
                     and a["velocity_limits_ok"] == b["velocity_limits_ok"]
                     for a, b in zip(loop, rows, strict=False))
    vec_rate = args.candidates / t_vec
    loop_rate = args.loop_candidates / t_loop
    out = {"preset": args.preset, "samples_per_candidate": None,
           "vectorised_candidates": args.candidates, "vectorised_s": t_vec,
           "vectorised_candidates_per_s": vec_rate,
           "loop_candidates": args.loop_candidates, "loop_s": t_loop,
           "loop_candidates_per_s": loop_rate, "speedup": vec_rate / loop_rate,
           "max_margin_difference_m": diff, "same_feasibility_flags": same_flags}
    p = params
    plan = build_task(p, args.steps)
    out["samples_per_candidate"] = int(len(plan.sample_times(
        per_step=p.eval_samples_per_step, step_time_s=p.step_time_s)))
    if args.sweep:
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            res = run_sweep(params, args.sweep, Path(d), jobs=args.jobs, seed=args.seed,
                            steps=args.steps, progress=True, energy_top=20, plots=False)
            out["sweep"] = {"candidates": args.sweep, "jobs": args.jobs,
                            "seconds_total": time.perf_counter() - t0,
                            "seconds_evaluation": res["seconds"],
                            "feasible": res["feasible"],
                            "best_margin_m": None if res["best"] is None
                            else res["best"]["stability_margin_m"]}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
