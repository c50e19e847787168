"""Closed-form batched IK against a numerical IK on the same targets, in the same run.

Run: .venv/bin/python benchmarks/bench_ik.py [--poses N]  (same as `aaubot bench ik`).
"""

import sys

from aaubot.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "ik", "--json", *sys.argv[1:]]))
