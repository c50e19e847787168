"""``aaubot bench sim``: how close the simulation runs to what MuJoCo itself allows.

Measured in one run, in one process (except the CLI start-up), on the walk model (the
virtual robot that ``aaubot walk`` builds from the default configuration), without video
unless stated.  Every fraction is a ratio of two rates measured in the same run, each rate
in steps per second of this process's CPU time (``time.process_time``): on a machine
shared with other jobs the wall-clock rates swing by a factor of five within a minute,
the CPU-time rates do not.  The wall-clock figures are in ``details``.

* ``raw_steps_per_s``: bare ``mj_step`` at 1 ms on the walk model, from the standing pose
  with the holding torques frozen (the physics alone).
* ``virtual_robot_fraction``: :class:`~aaubot.sim.robot.VirtualRobot` holding the pose
  in profile-position mode - every 1 ms the 23 emulated EPOS regulators and ``mj_step``,
  every 4 ms one sensor read with noise - in 1 ms steps per second, over raw.
* ``details.virtual_robot_fraction_of_replay``: the same virtual-robot rate over bare
  ``mj_step`` replaying that run's own joint torques plus one ``mj_forward`` per period
  (:func:`replay_steps_per_s`): what the emulation and the sensor models cost on top of
  the physics of the same motion.  Frozen holding torques (``raw_steps_per_s``) let the
  constraint solver converge in fewer iterations than the amplifiers' torques, which
  change every 1 ms; the replay has the same physics work as the virtual robot.
* ``closed_loop_fraction``: ``aaubot walk``'s loop (strategy B, the static-fast gait, the
  virtual robot, the truth recording; no plots, MCAP or video), simulated 1 ms steps per
  wall second of the loop, over raw.
* ``video_slowdown_fraction``: a walk of ``video_walk_seconds`` (default 13 s, 130
  frames) without and with the MP4 written (to a temporary directory):
  ``cpu_with_video / cpu_without - 1``, each the CPU time of the whole walk
  (plots and MCAP off), the renderer process's included (its start-up too): the
  slowdown if both had to share one core; on a free second core the renderer runs beside
  the loop.  The wall-clock ratio is in ``details.wall_clock``.
* ``strategy_a_tick_p99_ms``: p99 of strategy A's control tick (observers + controller +
  supervisor) in the dynamic gait.
* ``cli_help_s``: wall time of ``aaubot --help`` in a fresh interpreter (best of 3).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _walk_robot(settle_s: float = 0.2):
    """The walk's virtual robot, standing under a position hold for ``settle_s``."""
    from aaubot.sim.robot import VirtualRobot, position_command
    from aaubot.walk.config import apply_floor_friction, build_tree, sim_config

    tree = build_tree({}, {})
    cfg, desc = sim_config(tree)
    robot = VirtualRobot(cfg, None, desc=desc)
    apply_floor_friction(robot, float(tree["sim"]["floor_friction"]))
    robot.write(position_command(robot.q0_rad))
    robot.step(max(1, int(round(settle_s / cfg.control_period_s))))
    return robot


def raw_steps_per_s(seconds: float = 1.0) -> tuple[float, float]:
    """Bare ``mj_step`` rate on the walk model (holding torques frozen): (per CPU second,
    per wall second)."""
    import mujoco

    robot = _walk_robot()
    m, d = robot.model, robot.data
    n = max(1, int(round(seconds / m.opt.timestep)))
    step = mujoco.mj_step
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n):
        step(m, d)
    return n / (time.process_time() - c0), n / (time.perf_counter() - t0)


def virtual_robot_steps_per_s(seconds: float = 1.0) -> tuple[float, float]:
    """The virtual robot's 1 ms steps with one sensor read per period: (per CPU second,
    per wall second)."""
    robot = _walk_robot()
    periods = max(1, int(round(seconds / robot.control_period_s)))
    steps0 = robot.steps
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(periods):
        robot.step()
        robot.read()
    n = robot.steps - steps0
    return n / (time.process_time() - c0), n / (time.perf_counter() - t0)


def replay_steps_per_s(seconds: float = 1.0) -> tuple[float, float] | None:
    """Bare ``mj_step`` replaying the virtual robot's own motion: the joint torques its
    amplifiers applied in every 1 ms step of the :func:`virtual_robot_steps_per_s` run,
    recorded, then fed to ``mj_step`` from the same start state, with the one
    ``mj_forward`` per period that the sensor reading needs.  The physics of the same
    trajectory without the emulation and the sensor models: (per CPU second, per wall
    second); None without the compiled kernels."""
    import mujoco
    import numpy as np

    from aaubot.sim import mjkernel

    if not mjkernel.AVAILABLE:
        return None
    robot = _walk_robot()
    m, d = robot.model, robot.data
    start = mujoco.MjData(m)
    mujoco.mj_copyData(start, m, d)
    periods = max(1, int(round(seconds / robot.control_period_s)))
    n_sub = robot.config.substeps
    args = (robot._qpos, robot._qvel, robot._qadr, robot._vadr, robot._motor_gear,
            robot._q_ref, robot._motor_ktg, robot._motor_joint_i, robot._torque_joint,
            robot._actuator, robot._ctrl)
    ctrl = np.empty((periods * n_sub, m.nu))
    for p in range(periods):  # the same calls as VirtualRobot.step, one step at a time
        for s in range(n_sub):
            stage = int(mujoco.mjtStage.mjSTAGE_VEL) if robot._fresh else 0
            mjkernel.robot_steps(m, d, 1, stage, robot.regulator.x, robot.dt, args)
            robot._fresh = False
            ctrl[p * n_sub + s] = d.ctrl
        robot.read()
    data = mujoco.MjData(m)
    mujoco.mj_copyData(data, m, start)
    step, forward = mujoco.mj_step, mujoco.mj_forward
    t0, c0 = time.perf_counter(), time.process_time()
    k = 0
    for _ in range(periods):
        for _ in range(n_sub):
            data.ctrl[:] = ctrl[k]
            k += 1
            step(m, data)
        forward(m, data)
    n = periods * n_sub
    return n / (time.process_time() - c0), n / (time.perf_counter() - t0)


def _children_cpu_s() -> float:
    """CPU time of this process's ended child processes (the video renderer)."""
    import resource

    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def walk_wall_s(seconds: float, video: bool, gait: str = "static-fast",
                strategy: str = "B") -> tuple[float, float, dict]:
    """(loop wall s, whole-walk wall s, summary) of a ``seconds`` walk without plots and
    MCAP; with ``video`` the MP4 goes to a temporary directory.  The summary's
    ``details.whole_cpu_s`` is this process's CPU time for the whole walk."""
    from aaubot.walk.runner import WalkOptions, run_walk

    with tempfile.TemporaryDirectory(prefix="aaubot-bench-") as tmp:
        opts = WalkOptions(gait=gait, steps=4, strategy=strategy, seconds=seconds,
                           out=Path(tmp) if video else None, video=video, plots=False,
                           mcap=False, progress=False, measure_bare_sim=False)
        t0, c0, k0 = time.perf_counter(), time.process_time(), _children_cpu_s()
        res = run_walk(opts)
        whole = time.perf_counter() - t0
        res.summary["details"]["whole_cpu_s"] = time.process_time() - c0
        res.summary["details"]["children_cpu_s"] = _children_cpu_s() - k0  # the renderer
    return float(res.summary["details"]["wall_s"]), whole, res.summary


def cli_help_s(repeats: int = 3) -> float:
    """Best wall time of ``aaubot --help`` in a fresh interpreter."""
    env = dict(os.environ)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import sys; from aaubot.cli import main; "
                        "sys.argv = ['aaubot', '--help']; main()"],
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
                       check=False)
        best = min(best, time.perf_counter() - t0)
    return best


def _median(values: list[float]) -> float:
    import statistics

    return float(statistics.median(values))


def run_bench(seconds: float = 1.0, walk_seconds: float = 13.0,
              strategy_a_seconds: float = 2.0, repeats: int = 3,
              video_walk_seconds: float = 13.0) -> dict:
    """Every key of the bench (module docstring), with the settings it ran with.

    The physics rates are measured in ``repeats`` rounds (raw, virtual robot, replay, raw
    again); each round's fractions are against the mean of its two raw rates, and the
    reported fraction is the median over the rounds: this machine's CPU speed swings by up
    to 1.5x within a minute (a virtual machine), and a ratio of neighbours cancels that."""
    import platform

    rounds = []
    for _ in range(max(1, int(repeats))):
        raw, raw_wall = raw_steps_per_s(seconds)
        vr, vr_wall = virtual_robot_steps_per_s(seconds)
        replay = replay_steps_per_s(seconds)
        raw2, raw2_wall = raw_steps_per_s(seconds)  # raw before and after, mean
        rounds.append((raw, raw2, raw_wall, raw2_wall, vr, vr_wall, replay))
    raw_mean = _median([0.5 * (r[0] + r[1]) for r in rounds])
    raw_wall_mean = _median([0.5 * (r[2] + r[3]) for r in rounds])
    vr_fraction = _median([r[4] / (0.5 * (r[0] + r[1])) for r in rounds])
    vr_wall_fraction = _median([r[5] / (0.5 * (r[2] + r[3])) for r in rounds])
    vr = _median([r[4] for r in rounds])
    replay = None if rounds[0][6] is None else (_median([r[6][0] for r in rounds]),)
    vr_of_replay = None if replay is None else _median([r[4] / r[6][0] for r in rounds])
    raw, raw2 = rounds[-1][0], rounds[-1][1]
    raw_wall, raw2_wall = rounds[-1][2], rounds[-1][3]
    walk_wall_s(0.2, video=False)  # imports and caches once, before either walk is timed
    loop_wall, whole_loop_walk, s = walk_wall_s(walk_seconds, video=False)
    steps = round(float(s["duration_s"]) / 1e-3)
    loop_cpu = float(s["details"]["loop_cpu_s"])
    if video_walk_seconds == walk_seconds:  # the same walk: one run serves both
        whole_no_video_v, sn = whole_loop_walk, s
    else:
        _, whole_no_video_v, sn = walk_wall_s(video_walk_seconds, video=False)
    _, whole_video, sv = walk_wall_s(video_walk_seconds, video=True)
    _, _, sa = walk_wall_s(strategy_a_seconds, video=False, gait="dynamic", strategy="A")
    mp4 = sv.get("artefacts", {})
    cpu_nv, cpu_v = sn["details"]["whole_cpu_s"], sv["details"]["whole_cpu_s"]
    cpu_render = sv["details"]["children_cpu_s"]
    return {
        "raw_steps_per_s": raw_mean,
        "virtual_robot_fraction": vr_fraction,
        "closed_loop_fraction": steps / loop_cpu / raw_mean,
        "video_slowdown_fraction": (cpu_v + cpu_render) / cpu_nv - 1.0,
        "strategy_a_tick_p99_ms": sa["details"]["control_tick_ms"]["p99"],
        "cli_help_s": cli_help_s(),
        "details": {
            "rates": "steps per CPU second of this process (module docstring)",
            "raw_steps_per_s_before_after": [raw, raw2],
            "rounds": [{"raw_steps_per_s_before_after": [r[0], r[1]],
                        "virtual_robot_steps_per_s": r[4],
                        "replay_steps_per_s": None if r[6] is None else r[6][0]}
                       for r in rounds],
            "virtual_robot_steps_per_s": vr,
            "replay_steps_per_s": None if replay is None else replay[0],
            "virtual_robot_fraction_of_replay": vr_of_replay,
            "closed_loop_steps_per_s": steps / loop_cpu,
            "wall_clock": {
                "raw_steps_per_s_before_after": [raw_wall, raw2_wall],
                "virtual_robot_fraction": vr_wall_fraction,
                "closed_loop_fraction": steps / loop_wall / raw_wall_mean,
                "video_slowdown_fraction": whole_video / whole_no_video_v - 1.0},
            "walk": {"gait": "static-fast", "strategy": "B", "simulated_s":
                     float(s["duration_s"]), "loop_wall_s": loop_wall, "loop_cpu_s": loop_cpu,
                     "whole_wall_s_without_video": whole_no_video_v,
                     "whole_wall_s_with_video": whole_video,
                     "video_walk_simulated_s": float(sv["duration_s"]),
                     "whole_cpu_s_without_video": cpu_nv, "whole_cpu_s_with_video": cpu_v,
                     "renderer_cpu_s": cpu_render,
                     "video_slowdown_fraction_walk_process_only": cpu_v / cpu_nv - 1.0,
                     "video_frames": mp4.get("mp4_frames"),
                     "video_skipped": mp4.get("mp4_skipped")},
            "strategy_a": {"gait": "dynamic", "simulated_s": float(sa["duration_s"]),
                           "control_tick_ms": sa["details"]["control_tick_ms"],
                           "control_period_ms": sa["details"]["control_period_ms"],
                           "tick_timing": "wall clock (perf_counter) per tick"},
            "seconds": seconds, "walk_seconds": walk_seconds, "repeats": len(rounds),
            "load_average": list(os.getloadavg()), "cpus": os.cpu_count(),
            "machine": platform.machine(), "python": platform.python_version(),
        },
        "goals": {"virtual_robot_fraction": ">= 0.8", "closed_loop_fraction": ">= 0.5",
                  "video_slowdown_fraction": "<= 0.1", "strategy_a_tick_p99_ms": "<= 2.0"},
    }


__all__ = ["cli_help_s", "raw_steps_per_s", "replay_steps_per_s", "run_bench",
           "virtual_robot_steps_per_s", "walk_wall_s"]
