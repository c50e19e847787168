"""The seed's standing tests on the free virtual robot (Fig. 7.7, B.4, B.6): stand for 60 s,
then 5-degree steps on the right ankle roll (theta_2) and on the left arm (theta_19).

For each test and strategy: fell or not, and the steady-state error of the stepped joint
(mean and largest |error| over the last 5 s) and of all actuated joints.  Tests: ``stand``,
``step-2-5`` (the seed's step, theta_2 alone, both feet down), ``sway-5`` (theta_2 = +5 deg
with the other ankle and both hip rolls so that both soles stay flat) and ``step-19-5``.

    .venv/bin/python benchmarks/bench_control_steps.py                    # 60 s each, ~8 min
    .venv/bin/python benchmarks/bench_control_steps.py --seconds 20 --strategies A
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from aaubot.robot.joints import ACTUATED
from aaubot.walk.runner import WalkOptions, run_walk

TESTS = {"stand": None, "step-2-5": 2, "sway-5": 2, "step-19-5": 19}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--strategies", default="A,B")
    ap.add_argument("--tests", default=",".join(TESTS))
    args = ap.parse_args()
    act = [j.index for j in ACTUATED]
    for strategy in args.strategies.split(","):
        for test in args.tests.split(","):
            r = run_walk(WalkOptions(gait=test, strategy=strategy, seconds=args.seconds,
                                     video=False, progress=False))
            L = r.log
            last = L.time_s >= L.time_s[-1] - 5.0
            e = np.degrees(L.q_true[last] - L.q_ref[last])
            out = {"strategy": strategy, "test": test, "seconds": float(L.time_s[-1]),
                   "fell": r.summary["fell"], "fall": r.summary["details"]["fall"],
                   "all_joints_last5s_max_abs_deg": float(np.abs(e[:, act]).max()),
                   "all_joints_last5s_mean_abs_deg": float(np.abs(e[:, act]).mean())}
            j = TESTS.get(test)
            if j is not None:
                out["stepped_joint"] = j
                out["stepped_last5s_mean_error_deg"] = float(e[:, j - 1].mean())
                out["stepped_last5s_max_abs_deg"] = float(np.abs(e[:, j - 1]).max())
            print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
