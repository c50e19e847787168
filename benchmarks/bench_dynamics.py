"""Dynamics: M, RNEA, ABA calls/s on the full model and the analytical linearisation
against the finite-difference baseline, in the same run.

Run: .venv/bin/python benchmarks/bench_dynamics.py [--seconds S] [--repeats N]
(same as `aaubot bench dynamics --json`).
"""

import sys

from aaubot.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "dynamics", "--json", *sys.argv[1:]]))
