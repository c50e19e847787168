"""Soak benchmark (issue 13; not a test): does anything grow or get lost over a long run?

Two runs, each a subprocess tree whose resident memory (RSS, ``/proc/<pid>/status``) is
sampled every ``--every`` seconds:

* ``platform``: ``aaubot platform up --emulate --json --seconds S``.  From its status lines:
  the EPOS/FTS/IMU ``lost`` counters, the cycle counter and the emulation time (the lag of
  the emulation behind the CAN server's cycle must not grow: no queue builds up).
* ``walk``: ``aaubot walk --gait dynamic --steps N --no-video --json``.

Verdicts: RSS after warm-up (first ``--warmup`` fraction of the run) stays within 5 % per
process tree; no lost samples; the cycle-time - emulation-time lag does not grow.  Prints one
JSON document.

    nice -n 10 .venv/bin/python benchmarks/bench_soak.py platform --seconds 600
    nice -n 10 .venv/bin/python benchmarks/bench_soak.py walk --steps 200
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path


def _tree(pid: int) -> list[int]:
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            ppid = int(Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        children.setdefault(ppid, []).append(int(entry))
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo += children.get(p, [])
    return out


def _rss_kib(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def _cpu_ticks() -> tuple[int, int]:
    """(steal, total) jiffies of all CPUs from ``/proc/stat``: steal is the time the
    hypervisor gave this VM's CPUs to someone else (a soak on a starved VM runs slower)."""
    fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    return (fields[7] if len(fields) > 7 else 0), sum(fields[:8])


def _role(pid: int) -> str:
    """A process's part in the tree: its ``-m`` module and first argument after it (e.g.
    ``aaubot.platform.servers.serial_servers fts``), else its program name."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")
    except OSError:
        return "?"
    if "-m" in argv:
        i = argv.index("-m")
        rest = [a for a in argv[i + 2:i + 3] if a and not a.startswith("-")]
        return " ".join([argv[i + 1].removeprefix("aaubot."), *rest])
    return Path(argv[0]).name if argv and argv[0] else "?"


def _sample(proc: subprocess.Popen, every_s: float, samples: list, stop: threading.Event,
            per_role: dict | None = None):
    """``samples``: (t, RSS of the whole tree in KiB); ``per_role``: role -> [(t, KiB)]."""
    t0 = time.monotonic()
    while not stop.wait(every_s) and proc.poll() is None:
        t = time.monotonic() - t0
        rss = {p: _rss_kib(p) for p in _tree(proc.pid)}
        samples.append((t, sum(rss.values())))
        if per_role is not None:
            by_role: dict[str, int] = {}
            for p, kib in rss.items():
                role = _role(p)
                by_role[role] = by_role.get(role, 0) + kib
            for role, kib in by_role.items():
                per_role.setdefault(role, []).append((t, kib))


def _growth(samples: list[tuple[float, int]], warmup: float) -> dict:
    if len(samples) < 4:
        return {"samples": len(samples)}
    t_end = samples[-1][0]
    after = [kib for t, kib in samples if t >= warmup * t_end]
    base = after[0]
    tail = after[-max(1, len(after) // 10):]  # last tenth, against noise
    end = sum(tail) / len(tail)
    return {"samples": len(samples), "rss_after_warmup_mib": round(base / 1024, 1),
            "rss_end_mib": round(end / 1024, 1), "rss_max_mib": round(max(after) / 1024, 1),
            "growth_fraction": round((end - base) / base, 4),
            "flat_within_5_percent": abs(end - base) <= 0.05 * base}


def soak_platform(seconds: float, every_s: float, warmup: float) -> dict:
    proc = subprocess.Popen([sys.executable, "-m", "aaubot.cli", "platform", "up",
                             "--emulate", "--json", "--seconds", str(seconds)],
                            stdout=subprocess.PIPE, text=True)
    samples: list = []
    per_role: dict = {}
    stop = threading.Event()
    sampler = threading.Thread(target=_sample, args=(proc, every_s, samples, stop, per_role),
                               daemon=True)
    sampler.start()
    statuses = []
    doc: dict = {}
    for line in proc.stdout:
        doc = json.loads(line)
        if "cycle" in doc:
            statuses.append(doc)
    proc.wait()
    stop.set()
    final = doc
    lost = {g: sum(d["lost"] for d in statuses[-1]["devices"][g]) for g in ("epos", "fts", "imu")} \
        if statuses else {}
    lag = [(s["time_s"] - s["emulation_time_s"]) for s in statuses]
    n = len(lag)
    lag_growth = (sum(lag[-max(1, n // 10):]) / max(1, n // 10)
                  - sum(lag[int(warmup * n):int(warmup * n) + max(1, n // 10)])
                  / max(1, n // 10)) if n >= 10 else None
    return {"run": "platform up --emulate", "seconds": seconds, "exit_code": proc.returncode,
            "shutdown": final.get("shutdown"), "safe_state_reason": final.get("safe_state_reason"),
            "faults": final.get("faults"), "status_lines": n,
            "cycles": statuses[-1]["cycle"] if statuses else 0,
            "cycle_rate_hz": round(statuses[-1]["cycle"] / seconds, 1) if statuses else 0,
            "lost_samples": lost,
            "emulation_lag_s": {"after_warmup": round(lag[int(warmup * n)], 4) if n else None,
                                "end": round(lag[-1], 4) if n else None,
                                "growth_s": None if lag_growth is None
                                else round(lag_growth, 4)},
            "rss": _growth(samples, warmup),
            "rss_per_process": {role: _growth(s, warmup) for role, s in sorted(per_role.items())
                                if len(s) >= 0.5 * len(samples)},
            "amplifiers_enabled_at_exit": final.get("amplifiers_enabled_at_exit")}


def _watch_progress(stream, marks: dict) -> None:
    """Times (s since ``marks['t0']``) of the walk's progress bar: its first output (the
    control loop starts) and its last (the loop ends, within the bar's 1 s refresh)."""
    while True:
        chunk = stream.read1(4096) if hasattr(stream, "read1") else stream.read(4096)
        if not chunk:
            return
        t = time.monotonic() - marks["t0"]
        text = chunk.decode(errors="replace")
        if "walk:" in text:
            marks.setdefault("loop_start_s", t)
            marks["loop_end_s"] = t


def soak_walk(steps: int, every_s: float, warmup: float) -> dict:
    """RSS over the control loop only: planning (the preview gait and strategy precompute
    for all steps) before it and the summary after it allocate once by design; they are
    reported but not counted as growth.  The warm-up is the first ``warmup`` of the loop."""
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "aaubot.cli", "walk", "--gait", "dynamic",
                             "--steps", str(steps), "--no-video", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    samples: list = []
    marks: dict = {"t0": t0}
    stop = threading.Event()
    sampler = threading.Thread(target=_sample, args=(proc, every_s, samples, stop), daemon=True)
    sampler.start()
    watcher = threading.Thread(target=_watch_progress, args=(proc.stderr, marks), daemon=True)
    watcher.start()
    out = proc.stdout.read()
    proc.wait()
    watcher.join(5.0)
    stop.set()
    try:
        summary = json.loads(out)
    except ValueError:
        summary = {}
    start, end = marks.get("loop_start_s"), marks.get("loop_end_s")
    loop = [(t, kib) for t, kib in samples
            if start is not None and end is not None and start <= t <= end]
    loop = [(t - start, kib) for t, kib in loop]
    return {"run": f"walk --gait dynamic --steps {steps} --no-video", "exit_code":
            proc.returncode, "wall_s": round(time.monotonic() - t0, 1),
            "steps_completed": summary.get("steps_completed"), "fell": summary.get("fell"),
            "real_time_factor": summary.get("real_time_factor"),
            "loop_s": None if start is None or end is None else
            [round(start, 1), round(end, 1)],
            "rss_whole_run": _growth(samples, warmup),
            "rss": _growth(loop, warmup)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", choices=("platform", "walk"))
    ap.add_argument("--seconds", type=float, default=600.0, help="platform run length, s")
    ap.add_argument("--steps", type=int, default=200, help="walk steps")
    ap.add_argument("--every", type=float, default=2.0, help="RSS sample period, s")
    ap.add_argument("--warmup", type=float, default=0.2, help="warm-up fraction of the run")
    args = ap.parse_args()
    steal0, total0 = _cpu_ticks()
    doc = soak_platform(args.seconds, args.every, args.warmup) if args.run == "platform" \
        else soak_walk(args.steps, args.every, args.warmup)
    steal1, total1 = _cpu_ticks()
    doc["host"] = f"{os.uname().nodename}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}"
    doc["cpu_steal_fraction"] = round((steal1 - steal0) / max(1, total1 - total0), 3)
    print(json.dumps(doc, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
