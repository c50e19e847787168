"""One walk: plan the gait, build the robot and the controllers, run the loop, log, judge.

:func:`run_walk` is what ``aaubot walk`` calls.  The loop is the robot-I/O control loop of
:mod:`aaubot.control.loop`; everything else here (ground truth, pushes, video frames) is
instrumentation of the virtual robot and stays outside the controllers.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aaubot.control.loop import ControlLoop
from aaubot.control.posture import ImbalanceMeter
from aaubot.control.reference import Trajectory
from aaubot.control.supervisor import Supervisor, SupervisorConfig
from aaubot.errors import ConfigError
from aaubot.robot.joints import N_JOINTS
from aaubot.robot.wiring import N_MOTORS
from aaubot.walk.config import apply_floor_friction, build_tree, robot_limits, sim_config
from aaubot.walk.truth import MarginRecorder, TruthObserver, has_fallen

GAIT_PRESETS = {"static": "static", "dynamic": "dynamic"}
"""``--gait`` names -> gait presets (any other preset name or TOML path is passed through)."""
STRATEGIES = ("B", "A")


@dataclass(frozen=True)
class Push:
    """An impulse (N s) on the torso at a time (s), horizontal, ``direction_deg`` from +x."""

    impulse_n_s: float
    time_s: float
    direction_deg: float = 0.0

    @classmethod
    def parse(cls, text: str) -> Push:
        """``IMPULSE@TIME[:DIR]``, DIR = x, -x, y, -y or degrees from +x (default x)."""
        try:
            imp, rest = text.split("@", 1)
            when, _, d = rest.partition(":")
            named = {"x": 0.0, "+x": 0.0, "-x": 180.0, "y": 90.0, "+y": 90.0, "-y": -90.0}
            direction = named[d] if d in named else float(d) if d else 0.0
            p = cls(float(imp), float(when), direction)
        except (ValueError, KeyError):
            raise ConfigError(f"--push {text!r}: expected IMPULSE@TIME[:DIR] (N s, s, "
                              "x|-x|y|-y|degrees)") from None
        if not (p.impulse_n_s >= 0 and p.time_s >= 0 and math.isfinite(p.impulse_n_s)):
            raise ConfigError(f"--push {text!r}: impulse and time must be >= 0")
        return p


@dataclass
class WalkOptions:
    gait: str = "static"
    steps: int = 4
    strategy: str = "B"
    pushes: list[Push] = field(default_factory=list)
    assignments: dict[str, str] = field(default_factory=dict)
    out: Path | None = None
    backend: str = "sim"
    emulate: bool = False
    video: bool = True
    plots: bool = True
    mcap: bool = True
    progress: bool = True
    stop_on_fall: bool = True
    seconds: float | None = None  # run this long instead of the whole trajectory
    live_port: int | None = None  # serve the channels on ws://127.0.0.1:PORT (Foxglove)
    measure_bare_sim: bool = True  # time the bare simulator (0.5 s) for the summary; campaigns skip
    attach: str | None = None  # --backend platform: a running platform's shm name (issue 16)


@dataclass
class WalkLog:
    """Per-tick arrays of one walk (ticks run = ``n``)."""

    n: int
    time_s: np.ndarray
    q_true: np.ndarray
    q_meas: np.ndarray
    q_cmd: np.ndarray
    q_ref: np.ndarray
    zmp_true: np.ndarray
    zmp_est: np.ndarray
    zmp_ref: np.ndarray
    com_true: np.ndarray
    margin_m: np.ndarray
    phase_obs: np.ndarray
    phase_true: np.ndarray
    phase_plan: np.ndarray
    current_a: np.ndarray
    cmd_mode: np.ndarray
    cmd_position: np.ndarray
    cmd_current: np.ndarray
    fts: np.ndarray  # (n, 12) right F, M, left F, M (sensor frame)
    imu: np.ndarray  # (n, 10) quat, gyro, acc
    fz_true: np.ndarray  # (n, 2)
    toe_x: np.ndarray  # (n, 2) true toe-joint x, right and left
    torso_offset: np.ndarray  # (n, 2)
    compute_s: np.ndarray
    base_pose: np.ndarray  # (n, 7) true pelvis position (m) and orientation (w, x, y, z)

    @classmethod
    def empty(cls, n: int) -> WalkLog:
        f = lambda *s: np.full((n, *s), np.nan)  # noqa: E731
        return cls(0, f(), f(N_JOINTS), f(N_JOINTS), f(N_JOINTS), f(N_JOINTS), f(2), f(2),
                   f(2), f(3), f(), np.zeros(n, int), np.zeros(n, int), np.zeros(n, int),
                   f(N_MOTORS), np.zeros((n, N_MOTORS), np.int8), f(N_MOTORS), f(N_MOTORS),
                   f(12), f(10), f(2), f(2), f(2), f(), f(7))

    def trimmed(self) -> WalkLog:
        kw = {k: (v[: self.n] if isinstance(v, np.ndarray) else v)
              for k, v in self.__dict__.items()}
        return WalkLog(**kw)


@dataclass
class WalkResult:
    summary: dict
    log: WalkLog
    reference: Trajectory
    trips: list
    artefacts: dict


def test_reference(gait: str, period: float, seconds: float) -> Trajectory | None:
    """The standing tests as references: ``stand`` (zero pose), ``step-<joint>-<deg>[@<s>]``
    (a step on one joint at 2 s or the given time, seed Fig. 7.7 / B.4) and ``sway-<deg>``
    (the ankle-roll step with both legs leaning as a parallelogram); None for a gait name."""
    from aaubot.control.reference import standing, step_test, sway_step

    if gait == "stand":
        return standing(seconds, period_s=period)
    if gait.startswith("sway-"):
        try:
            deg = float(gait.split("-", 1)[1])
        except ValueError:
            raise ConfigError(f"--gait {gait!r}: expected sway-<degrees>, e.g. sway-5") from None
        return sway_step(np.radians(deg), seconds, period_s=period)
    if gait.startswith("step-"):
        try:
            spec, _, at = gait.partition("@")
            _, joint, deg = spec.split("-", 2)
            t_step = 2.0 if not at else float(at)
            if not (math.isfinite(t_step) and t_step >= 0.0):
                raise ValueError
            return step_test(int(joint), np.radians(float(deg)), seconds, t_step_s=t_step,
                             period_s=period)
        except ValueError:
            raise ConfigError(f"--gait {gait!r}: expected step-<joint number>-<degrees>"
                              "[@<step time, s >= 0>], e.g. step-2-5 or "
                              "step-19-5@0.5") from None
    return None


def gait_preset_control(gait: str) -> dict:
    """The controller settings of the ``--gait`` preset (none for the standing tests)."""
    from aaubot.gait.params import preset_control

    if test_reference(gait, 0.004, 0.01) is not None:
        return {}
    return preset_control(GAIT_PRESETS.get(gait, gait))


def plan_reference(tree: dict, gait: str, steps: int, seconds: float | None = None
                   ) -> tuple[Trajectory, dict]:
    """The gait plan at the control period, in the robot frame."""
    from aaubot.gait.plan import plan

    if steps < 0:
        raise ConfigError(f"--steps must be >= 0, got {steps}")
    period = float(tree["control"]["loop"]["period_s"])
    test = test_reference(gait, period, 10.0 if seconds is None else seconds)
    if test is not None:
        return test, {}
    preset = GAIT_PRESETS.get(gait, gait)
    overrides = dict(tree["gait"])
    overrides.setdefault("control_rate_hz", 1.0 / period)
    g = plan(preset, steps=steps, overrides=overrides)
    if abs(g.period_s - period) > 1e-9:
        raise ConfigError(f"gait period {g.period_s} s differs from the control period "
                          f"{period} s (set gait.control_rate_hz)")
    scores = g.meta.get("scores", {})
    tr = Trajectory.from_arrays(period, g.q_rad, g.zmp_m, g.gcom_m, g.phases,
                                name=f"{preset} x {steps}", notes={"gait": scores})
    settle = float(tree["walk"]["settle_s"])
    if settle > 0:
        k = int(round(settle / period))
        tr = Trajectory(period, np.vstack([np.tile(tr.q_rad[0], (k, 1)), tr.q_rad]),
                        np.vstack([np.zeros((k, N_JOINTS)), tr.qd_rad_s]),
                        np.vstack([np.tile(tr.zmp_m[0], (k, 1)), tr.zmp_m]),
                        np.vstack([np.tile(tr.gcom_m[0], (k, 1)), tr.gcom_m]),
                        np.concatenate([np.full(k, tr.phase_index[0]), tr.phase_index]),
                        tr.name, tr.notes)
    return tr, scores


def make_controller(strategy: str, tree: dict, q0: np.ndarray | None = None):
    if strategy == "B":
        from aaubot.control.strategy_b import StrategyB

        return StrategyB(tree["control"])
    if strategy == "A":
        from aaubot.control.strategy_a import StrategyA

        return StrategyA(tree["control"], q0)
    raise ConfigError(f"--strategy {strategy!r}: choose B or A")


def make_robot(backend: str, tree: dict, q0: np.ndarray, emulate: bool = False,
               attach: str | None = None):
    if attach is not None:  # a platform that is already up (issue 16): only its robot I/O
        if backend != "platform" or emulate:
            raise ConfigError("--attach needs --backend platform and no --emulate")
        return _AttachedPlatform(attach, float(tree["control"]["loop"]["period_s"]))
    if backend == "sim":
        from aaubot.sim.robot import VirtualRobot

        cfg, desc = sim_config(tree)
        robot = VirtualRobot(cfg, q0, desc=desc)
        apply_floor_friction(robot, float(tree["sim"]["floor_friction"]))
        return robot
    if backend == "platform":
        try:
            from aaubot.platform.robotio import PlatformConfig, open_platform
        except ImportError:
            raise ConfigError("--backend platform is not available yet: the platform's "
                              "shared-memory RobotIO (aaubot.platform.robotio) does not "
                              "exist in this build; use --backend sim") from None
        if not emulate:
            raise ConfigError("--backend platform needs --emulate here: there is no robot "
                              "hardware on this machine")
        from aaubot.platform.servers.simspec import SimSpec

        sim, desc = sim_config(tree)  # the emulated robot is the one the sim backend runs
        cfg = PlatformConfig(period_s=float(tree["control"]["loop"]["period_s"]),
                             seed=int(tree["sim"]["seed"]),
                             q0_deg=tuple(float(v) for v in np.degrees(q0)),
                             sim=SimSpec(sim, desc, float(tree["sim"]["floor_friction"])))
        try:
            io, handle = open_platform(emulate=True, config=cfg)
        except ImportError as exc:
            raise ConfigError(f"--backend platform is not available yet: {exc}; use "
                              "--backend sim") from None
        return _PlatformRobot(io, handle)
    raise ConfigError(f"--backend {backend!r}: choose sim or platform")


class _AttachedPlatform:
    """A running platform's robot I/O, attached at the first read: a lockstep platform
    starts cycling (and waiting for commands) when a controller attaches, so the walk
    attaches once its controller is built.  The checks (homed, period) come first."""

    def __init__(self, name: str, period_s: float):
        from aaubot.platform.robotio import attach_platform

        probe = attach_platform(name, require_homed=True, attach=False)
        try:
            if abs(probe.period_s - period_s) > 1e-12:
                raise ConfigError(f"platform {name!r} cycles at {probe.period_s} s, the walk "
                                  f"at {period_s} s")
        finally:
            probe.close()
        self.name = name
        self.control_period_s = period_s
        self.io = None

    def read(self):
        if self.io is None:
            from aaubot.platform.robotio import attach_platform

            self.io = attach_platform(self.name, require_homed=True)
        return self.io.read()

    def write(self, command) -> None:
        self.io.write(command)

    def step(self) -> None:
        self.io.step()

    def close(self) -> None:  # the amplifiers off; the platform stays up
        if self.io is not None:
            self.io.close()


class _PlatformRobot:
    """The platform's RobotIO with the process handle it owns (closed together)."""

    def __init__(self, io, handle):
        self.io, self.handle = io, handle
        self.control_period_s = io.control_period_s

    def read(self):
        return self.io.read()

    def write(self, command) -> None:
        self.io.write(command)

    def step(self) -> None:
        self.io.step()

    def close(self) -> None:
        try:
            self.io.close()
        finally:
            self.handle.close()


def bare_sim_rtf(tree: dict, q0: np.ndarray, seconds: float = 0.5) -> float:
    """Real-time factor of the simulator alone (hold command, no controller), same process."""
    from aaubot.sim.robot import VirtualRobot, position_command

    cfg, desc = sim_config(tree)
    robot = VirtualRobot(cfg, q0, desc=desc)
    robot.write(position_command(q0))
    n = max(1, int(round(seconds / cfg.control_period_s)))
    t0 = time.perf_counter()
    for _ in range(n):
        robot.step()
    wall = time.perf_counter() - t0
    return n * cfg.control_period_s / wall


def run_walk(opts: WalkOptions) -> WalkResult:
    """Plan, run, judge; artefacts written to ``opts.out`` when given.  The whole walk runs
    with the ``robot.limits`` reading of Table 5.3 (:func:`~aaubot.walk.config.robot_limits`)."""
    from aaubot.robot.description import use_limits

    if opts.strategy not in STRATEGIES:
        raise ConfigError(f"--strategy {opts.strategy!r}: choose B or A")
    gait_control = gait_preset_control(opts.gait)
    tree = build_tree(opts.assignments, gait_control)
    with use_limits(robot_limits(tree)):
        return _run_walk(opts, tree, gait_control)


def _run_walk(opts: WalkOptions, tree: dict, gait_control: dict) -> WalkResult:
    from aaubot.walk.summary import summarize

    reference, gait_scores = plan_reference(tree, opts.gait, opts.steps, opts.seconds)
    ticks = reference.n if opts.seconds is None else int(round(opts.seconds / reference.period_s))
    if gait_scores and gait_scores.get("feasible") is False:
        print(f"aaubot walk: warning: the gait plan is infeasible: "
              f"{gait_scores.get('infeasible_because')}", file=sys.stderr)
    try:
        robot = make_robot(opts.backend, tree, reference.q_rad[0], opts.emulate, opts.attach)
    except ConfigError as exc:
        if gait_scores and gait_scores.get("feasible") is False:
            raise ConfigError(f"{exc} -- the {opts.gait!r} gait plan is infeasible "
                              f"({gait_scores.get('infeasible_because')})") from None
        raise
    controller = make_controller(opts.strategy, tree, reference.q_rad[0])
    if hasattr(controller, "plan_ticks"):  # precompute what this run needs, no more
        controller.plan_ticks = ticks
    supervisor = Supervisor(SupervisorConfig.from_dict(tree["control"]["supervisor"]))
    loop = ControlLoop(robot, controller, supervisor, reference)
    loop.reset()
    w = tree["walk"]
    sim = opts.backend == "sim"
    truth = TruthObserver(robot, float(w["support_force_n"]), reference.phase(0)) if sim else None
    log = WalkLog.empty(ticks)
    meter = ImbalanceMeter(reference.period_s,
                           float(tree["control"]["load_sharing"]["imbalance_window_s"]),
                           float(tree["control"]["load_sharing"]["imbalance_floor_fraction"]))
    pushes = sorted(opts.pushes, key=lambda p: p.time_s)
    push_ticks = max(1, int(round(float(w["push_duration_s"]) / reference.period_s)))
    torso_body = None
    if sim:
        names = [lk.name for lk in robot.desc.links]
        torso_body = int(robot.index.link_body[names.index("torso")])
    active_push: list = []
    fall = {"tick": None, "why": None}
    video = _VideoWriter.open(opts, w, robot) if (sim and opts.video and opts.out) else None
    every_frame = max(1, int(round(float(w["video_speedup"])
                                   / (float(w["video_fps"]) * reference.period_s))))
    bar = _progress(ticks, opts.progress)
    wall_hooks = [0.0]
    margins = MarginRecorder(ticks)  # the support polygons are built after the run
    from aaubot.viz.live import open_live

    try:
        live = open_live(opts.live_port, reference.period_s, f"aaubot walk {opts.gait}")
    except BaseException:  # e.g. the port is taken: release what is open, then say why
        if video is not None:
            video.close()
        robot.close()
        raise

    def hook(k: int, snap, cmd) -> bool:
        t_h = time.perf_counter()
        i = k
        log.n = i + 1
        d = getattr(controller, "diag", None)
        log.time_s[i] = snap.time_s
        log.q_meas[i] = snap.joint_position_rad
        log.current_a[i] = snap.motor_current_a
        log.fts[i, :3], log.fts[i, 3:6] = snap.fts_right.force_n, snap.fts_right.moment_nm
        log.fts[i, 6:9], log.fts[i, 9:] = snap.fts_left.force_n, snap.fts_left.moment_nm
        log.imu[i, :4], log.imu[i, 4:7] = snap.imu.orientation_wxyz, snap.imu.rate_of_turn_rad_s
        log.imu[i, 7:] = snap.imu.acceleration_m_s2
        log.cmd_mode[i], log.cmd_position[i] = cmd.mode, cmd.position_rad
        log.cmd_current[i] = cmd.current_a
        ref = reference.sample(k)
        log.q_ref[i], log.zmp_ref[i], log.phase_plan[i] = ref.q_rad, ref.zmp_m, ref.phase.value
        if d is not None:
            log.q_cmd[i] = d.q_cmd_rad if d.q_cmd_rad is not None else ref.q_rad
            if d.zmp is not None and d.zmp.zmp_m is not None:
                log.zmp_est[i] = d.zmp.zmp_m
            log.phase_obs[i] = d.phase.value
            log.torso_offset[i] = d.torso_offset_rad
        if not supervisor.tripped:  # the safe state turns the second motors off by design
            meter.update(snap.motor_current_a)
        stop = False
        if truth is not None:
            ts = truth.sample()  # state after this tick's step
            log.q_true[i] = ts.q_rad
            log.base_pose[i] = robot.data.qpos[:7]  # free joint of the pelvis (MuJoCo)
            log.com_true[i] = ts.com_m
            log.phase_true[i] = ts.phase.value
            log.fz_true[i] = (ts.fz_n["right"], ts.fz_n["left"])
            log.toe_x[i] = (ts.sole_pose["right"][0][0], ts.sole_pose["left"][0][0])
            if ts.zmp_m is not None:
                log.zmp_true[i] = ts.zmp_m
                margins.record(i, ts, reference.phase(k + 1))
            why = has_fallen(ts, float(w["fall_min_base_height_m"]),
                             float(w["fall_max_torso_tilt_deg"]))
            if why is not None and fall["tick"] is None:
                fall["tick"], fall["why"] = i, why
                stop = opts.stop_on_fall
            # pushes: a horizontal force J / duration on the torso for `push_ticks` periods
            t_next = (k + 1) * reference.period_s
            while pushes and pushes[0].time_s <= t_next + 1e-12:
                p = pushes.pop(0)
                a = math.radians(p.direction_deg)
                f = p.impulse_n_s / (push_ticks * reference.period_s)
                active_push.append([np.array([f * math.cos(a), f * math.sin(a), 0.0]), push_ticks])
            total = np.zeros(3)
            for ap in active_push:
                total += ap[0]
                ap[1] -= 1
            active_push[:] = [ap for ap in active_push if ap[1] >= 0]
            robot.data.xfrc_applied[torso_body, :3] = total
            if video is not None and k % every_frame == 0:
                video.frame(robot, ts)
        else:  # no simulator truth: the IMU's torso tilt is the fall criterion
            qw, qx, qy, _ = snap.imu.orientation_wxyz
            tilt = math.degrees(math.acos(max(-1.0, min(1.0, 1 - 2 * (qx * qx + qy * qy)))))
            if tilt > float(w["fall_max_torso_tilt_deg"]) and fall["tick"] is None:
                fall["tick"], fall["why"] = i, f"IMU: torso tilted {tilt:.1f} deg"
                stop = opts.stop_on_fall
        if bar is not None:
            bar.update(1)
        if live is not None:
            live.tick(log, i)
        wall_hooks[0] += time.perf_counter() - t_h
        return stop

    t0 = time.perf_counter()
    cpu0 = time.process_time()
    try:
        result = loop.run(ticks=ticks, on_tick=hook)
    finally:
        if bar is not None:
            bar.close()
        if video is not None:
            video.close()
        if live is not None:
            live.close()
        robot.close()
    wall = time.perf_counter() - t0
    loop_cpu_s = time.process_time() - cpu0
    margins.margins_m(log.margin_m)  # the true ZMP's margin in the planned phase's polygon
    log.compute_s[: result.ticks] = result.compute_s
    log = log.trimmed()
    rtf_bare = bare_sim_rtf(tree, reference.q_rad[0]) if sim and opts.measure_bare_sim \
        else None
    timing = {"wall_s": wall, "instrumentation_s": wall_hooks[0],
              "loop_wall_s": wall - wall_hooks[0], "bare_sim_rtf": rtf_bare,
              "compute_ms": result.compute_percentiles_ms()}
    summary = summarize(log, reference, fall, meter, supervisor, timing, tree, opts,
                        gait_scores)
    summary["details"]["gait_control"] = gait_control  # the preset's controller settings
    summary["details"]["loop_cpu_s"] = loop_cpu_s  # this process's CPU time in the loop
    artefacts: dict = {}
    if opts.out is not None:
        from aaubot.walk.artefacts import write_artefacts

        artefacts = write_artefacts(opts.out, summary, log, reference, tree, opts, video)
        summary["artefacts"] = artefacts
        (Path(opts.out) / "summary.json").write_text(_json(summary))
    return WalkResult(summary, log, reference, [t.to_json() for t in supervisor.log], artefacts)


def _json(obj) -> str:
    import json

    return json.dumps(obj, indent=2, allow_nan=False) + "\n"


def _progress(total: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc="walk", unit="tick", file=sys.stderr, mininterval=1.0,
                leave=False)


class _VideoWriter:
    """MP4 of the walk: the states of the frames are recorded during the walk and rendered
    in a second process (:class:`aaubot.viz.render.VideoRecorder`); records why not when
    rendering is unavailable (no EGL) and lets the walk finish."""

    def __init__(self, path: Path, recorder):
        self.path, self.recorder = path, recorder
        self.frames = 0
        self.skipped: str | None = None

    @classmethod
    def open(cls, opts: WalkOptions, w: dict, robot) -> _VideoWriter:
        path = Path(opts.out) / "walk.mp4"
        try:
            from aaubot.sim.model import variant_xml
            from aaubot.viz.render import VideoRecorder

            path.parent.mkdir(parents=True, exist_ok=True)
            xml = variant_xml(robot.config.variant, robot.desc)
            recorder = VideoRecorder(xml, path, int(w["video_width"]), int(w["video_height"]),
                                     float(w["video_fps"]), robot.index.foot_geoms)
            return cls(path, recorder)
        except Exception as exc:  # noqa: BLE001 - any rendering failure: no video, walk on
            v = cls(path, None)
            v.skipped = f"{type(exc).__name__}: {exc}"
            return v

    def frame(self, robot, truth) -> None:
        """Queue the state after this tick (a truth sample of it) for one frame."""
        if self.recorder is None:
            return
        self.recorder.add(truth.time_s, truth.phase.name, robot.data.qpos,
                          truth.fz_n["right"], truth.fz_n["left"], truth.zmp_m, truth.com_m)

    def close(self) -> None:
        if self.recorder is not None:
            self.frames, error = self.recorder.close()
            if error is not None:
                self.skipped = error
            self.recorder = None


__all__ = ["GAIT_PRESETS", "Push", "WalkLog", "WalkOptions", "WalkResult", "bare_sim_rtf",
           "make_controller", "make_robot", "plan_reference", "run_walk"]
