"""`aaubot sim ...`: the virtual robot's server, verification scenarios and rendering."""

from __future__ import annotations

import argparse
import dataclasses
import logging
from pathlib import Path

from aaubot.cli import print_json
from aaubot.cli_types import (
    float_in,
    input_file,
    int_in,
    output_file,
    port_number,
    positive_float,
    seed_int,
)
from aaubot.errors import ConfigError

_positive_float = positive_float  # the name other sim subcommands use


def _config(args: argparse.Namespace):
    from aaubot.sim.robot import PositionServo, SimConfig
    from aaubot.sim.sensors import SensorNoise

    noise = SensorNoise() if getattr(args, "noise", False) else SensorNoise.none()
    return SimConfig(control_period_s=args.control_period_ms / 1000.0, seed=args.seed,
                     noise=noise, position_servo=PositionServo(args.servo))


def _common(p: argparse.ArgumentParser, noise_default: bool = False) -> None:
    p.add_argument("--control-period-ms", type=_positive_float, default=4.0,
                   help="control period in ms, a whole number of 1 ms EPOS steps (default 4)")
    p.add_argument("--seed", type=seed_int, default=0, help="noise seed (default 0)")
    p.add_argument("--servo", choices=["epos", "webots"], default="epos",
                   help="position modes run the emulated EPOS PID (default) or the seed's "
                        "Webots P-on-velocity servo (eq. 7.17)")
    if noise_default:
        p.add_argument("--no-noise", dest="noise", action="store_false",
                       help="switch the sensor noise off")
    else:
        p.add_argument("--noise", action="store_true", help="switch the sensor noise on")


def _serve(args: argparse.Namespace) -> int:
    from aaubot.sim.server import SimServer

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    try:
        server = SimServer(_config(args), host=args.host, port=args.port,
                           single_motor=args.single_motor, idle_timeout_s=args.idle_timeout_s)
    except OSError as exc:  # e.g. the port is busy
        raise ConfigError(f"cannot listen on {args.host}:{args.port}: "
                          f"{exc.strerror or exc}") from None
    print(f"aaubot sim: lockstep server (protocol v1) on {server.host}:{server.port}",
          flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        server.shutdown()
    return 0


def _stand(args: argparse.Namespace) -> int:
    from aaubot.robotio.interface import AmplifierMode
    from aaubot.sim.scenarios import stand

    mode = {"profile-position": AmplifierMode.PROFILE_POSITION,
            "position": AmplifierMode.POSITION}[args.mode]
    res = stand(args.seconds, _config(args), mode=mode, single_motor=args.single_motor)
    doc = dataclasses.asdict(res)
    if args.json:
        print_json(doc)
    else:
        state = f"FELL at {res.fell_at_s:.3f} s" if res.fell else "stood"
        print(f"{state}: {res.seconds:.1f} s, max base tilt {res.max_base_tilt_deg:.4f} deg, "
              f"min base height {res.min_base_height_m:.4f} m, real-time factor "
              f"{res.real_time_factor:.2f}")
    return 1 if res.fell else 0


def _verify_kinematics(args: argparse.Namespace) -> int:
    from aaubot.sim.scenarios import verify_kinematics

    res = verify_kinematics(args.settle_s)
    if args.json:
        print_json(dataclasses.asdict(res))
    else:
        for p in res.phases:
            print(f"SSP-{p.support[0].upper()}: max joint position error {p.max_error_m * 1e3:.4f}"
                  f" mm (worst {p.worst_joint}), chain end {p.chain_end_error_m * 1e3:.4f} mm")
        print(f"max_error_m = {res.max_error_m:.3e} (seed App. A.2: 0.004 m)")
    return 0 if res.max_error_m <= 1e-3 else 1


def _arm_step(args: argparse.Namespace) -> int:
    from aaubot.sim.scenarios import arm_step

    res = arm_step(args.step_deg, args.seconds, config=_config(args))
    doc = dataclasses.asdict(res)
    if not args.trace:
        doc.pop("time_s")
        doc.pop("angle_deg")
    if args.json:
        print_json(doc)
    else:
        print(f"{res.joint} step {res.step_deg} deg: rise {res.rise_time_s:.3f} s, settling "
              f"(2 %) {res.settling_time_s:.3f} s, overshoot {res.overshoot_percent:.2f} %, "
              f"steady-state error {res.steady_state_error_deg:.2e} deg")
    return 0


def _inverse_dynamics(args: argparse.Namespace) -> int:
    from aaubot.sim.scenarios import inverse_dynamics_check

    res = inverse_dynamics_check(args.samples, args.seed)
    if args.json:
        print_json(dataclasses.asdict(res))
    else:
        print(f"mj_inverse vs Pinocchio RNEA (+ armature), {res.n_samples} samples: max error "
              f"{res.max_abs_error:.2e} (relative {res.max_rel_error:.2e}); armature alone "
              f"up to {res.armature_effect:.1f} N m")
    return 0


def _render(args: argparse.Namespace) -> int:
    args.output = Path(args.output)
    args.trajectory = None if args.trajectory is None else Path(args.trajectory)
    if args.output.suffix.lower() not in (".png", ".mp4"):
        raise ConfigError(f"output must end in .png or .mp4, not {args.output.name!r}")
    from aaubot.viz.render import parse_video_size, render_scenario

    width, height = (args.width, args.height) if args.video_size is None else \
        parse_video_size(args.video_size)
    written = render_scenario(args.output, trajectory_csv=args.trajectory,
                              seconds=args.seconds, fps=args.fps, width=width,
                              height=height, config=_config(args))
    print(f"wrote {written}")
    return 0


def _bench_sim(args: argparse.Namespace) -> int:
    from aaubot.sim.bench import run_bench

    doc = run_bench(seconds=args.seconds, walk_seconds=args.walk_seconds,
                    repeats=args.repeats, video_walk_seconds=args.video_walk_seconds)
    if args.json:
        print_json(doc)
    else:
        for key in ("raw_steps_per_s", "virtual_robot_fraction", "closed_loop_fraction",
                    "video_slowdown_fraction", "strategy_a_tick_p99_ms", "cli_help_s"):
            goal = doc["goals"].get(key, "")
            print(f"{key:24s} {doc[key]:12.4g}  {goal}")
    return 0


def register(groups: dict[str, argparse._SubParsersAction]) -> None:
    if "bench" in groups:
        _register_bench(groups["bench"])
    _register_sim(groups)


def _register_bench(bench: argparse._SubParsersAction) -> None:
    b = bench.add_parser(
        "sim", help="simulation speed: raw mj_step, virtual robot, closed loop, video, "
                    "strategy A tick, CLI start-up (issue 12 keys)")
    b.add_argument("--seconds", type=_positive_float, default=1.0,
                   help="simulated time of the raw and virtual-robot runs, s (default 1)")
    b.add_argument("--walk-seconds", type=_positive_float, default=13.0,
                   help="simulated time of the closed-loop walk, s (default 13: the start "
                        "and the first step of static-fast, so that the start-up does not "
                        "dominate)")
    b.add_argument("--video-walk-seconds", type=_positive_float, default=13.0,
                   help="simulated time of the two walks (without and with the MP4) that "
                        "video_slowdown_fraction compares, s (default 13: 130 frames at the "
                        "walk's 10 frames/s, so the renderer's start-up of ~2 s CPU does not "
                        "dominate; equal to --walk-seconds: the closed-loop walk is reused)")
    b.add_argument("--repeats", type=int, choices=range(1, 21), default=3, metavar="N",
                   help="rounds of the raw / virtual-robot / replay rates; each fraction is "
                        "the median over the rounds (default 3, 1..20)")
    b.add_argument("--json", action="store_true", help="print JSON (rates per wall second, "
                                                       "fractions of raw, times in s / ms)")
    b.set_defaults(func=_bench_sim)


def _register_sim(groups: dict[str, argparse._SubParsersAction]) -> None:
    sim = groups["sim"]
    p = sim.add_parser("serve", help="lockstep simulator server (seed Table 4.2 calls, "
                                     "docs/sim-protocol.md)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default "
                                                       "127.0.0.1)")
    p.add_argument("--port", type=port_number, default=7450,
                   help="TCP port (default 7450; 0 = any)")
    p.add_argument("--single-motor", action="store_true",
                   help="run the dual-motor joints on one motor (seed 7.3.1 approach 3)")
    p.add_argument("--idle-timeout-s", type=_positive_float, default=600.0,
                   help="drop a client silent for this long (default 600 s)")
    _common(p)
    p.set_defaults(func=_serve)

    p = sim.add_parser("stand", help="stand in the zero pose under position control")
    p.add_argument("--seconds", type=_positive_float, default=30.0, help="simulated time, s")
    p.add_argument("--mode", choices=["profile-position", "position"],
                   default="profile-position", help="amplifier mode (default profile-position)")
    p.add_argument("--single-motor", action="store_true",
                   help="second motors of the dual joints disabled (seed fallback)")
    p.add_argument("--json", action="store_true", help="print JSON")
    _common(p, noise_default=True)
    p.set_defaults(func=_stand)

    p = sim.add_parser("verify-kinematics",
                       help="seed App. A.2: Table A.1 angles, simulator vs kinematic model")
    p.add_argument("--settle-s", type=_positive_float, default=3.0,
                   help="time to drive and settle the joints, s (default 3)")
    p.add_argument("--json", action="store_true", help="print JSON (max_error_m in m)")
    p.set_defaults(func=_verify_kinematics)

    p = sim.add_parser("arm-step", help="seed Fig. 7.13: left-arm step, profile-position mode")
    p.add_argument("--step-deg", type=float_in(-180.0, 180.0), default=-10.0,
                   help="step in deg (default -10; Table 5.3 allows +6/-33)")
    p.add_argument("--seconds", type=_positive_float, default=2.0, help="duration, s")
    p.add_argument("--trace", action="store_true", help="include the time series in the JSON")
    p.add_argument("--json", action="store_true", help="print JSON")
    _common(p)
    p.set_defaults(func=_arm_step)

    p = sim.add_parser("inverse-dynamics",
                       help="MuJoCo mj_inverse vs Pinocchio RNEA on the same model")
    p.add_argument("--samples", type=int_in(1, 1_000_000), default=50,
                   help="random (q, v, a) samples")
    p.add_argument("--seed", type=seed_int, default=0, help="random seed")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_inverse_dynamics)

    p = sim.add_parser("render", help="render the stand test or a trajectory to PNG/MP4 "
                                      "(headless, MUJOCO_GL=egl) with support polygon, ZMP, CoM")
    p.add_argument("-o", "--output", type=output_file, required=True,
                   help="output .png or .mp4")
    p.add_argument("--trajectory", type=input_file, default=None,
                   help="CSV with columns time_s,phase,q1_rad..q19_rad, played in profile-"
                        "position mode (default: the zero-pose stand)")
    p.add_argument("--seconds", type=_positive_float, default=None,
                   help="duration, s (default: the trajectory's, or 3 s)")
    p.add_argument("--fps", type=_positive_float, default=30.0, help="video frame rate")
    p.add_argument("--width", type=int_in(16, 8192), default=640, help="image width, px")
    p.add_argument("--height", type=int_in(16, 8192), default=480, help="image height, px")
    p.add_argument("--video-size", default=None, metavar="WxH",
                   help="image size in pixels, e.g. 1280x720 (overrides --width/--height)")
    _common(p)
    p.set_defaults(func=_render)
