"""``aaubot walk``: the main job -- the virtual AAU-BOT1 walks a planned gait under a
control strategy, and the run is judged, plotted, logged and filmed."""

from __future__ import annotations

import argparse
from pathlib import Path

from aaubot.cli_types import float_in, int_in, port_number

SUMMARY_KEYS = ("steps_completed", "fell", "distance_m", "steady_speed_m_s", "duration_s",
                "joint_tracking_rms_deg", "joint_tracking_max_deg", "zmp_tracking_mean_error_m",
                "zmp_inside_support_fraction", "min_zmp_margin_m", "zmp_estimate_rms_error_m",
                "phase_observer_accuracy", "dual_motor_max_imbalance", "real_time_factor")


def _walk(args: argparse.Namespace) -> int:
    from aaubot.cli import print_json
    from aaubot.cli_types import prepare_out_dir, record_results

    before = None
    if args.out is not None:  # before any work: no stale artefact beside new results
        before = prepare_out_dir(args.out, force=args.force)
    from aaubot.control.config import parse_assignments
    from aaubot.walk.runner import Push, WalkOptions, run_walk

    assignments = parse_assignments(args.set)
    if args.video_size is not None:
        from aaubot.viz.render import parse_video_size

        w, h = parse_video_size(args.video_size)
        assignments.update({"walk.video_width": str(w), "walk.video_height": str(h)})
    opts = WalkOptions(
        gait=args.gait, steps=args.steps, strategy=args.strategy,
        pushes=[Push.parse(p) for p in args.push or []],
        assignments=assignments, out=args.out, backend=args.backend,
        emulate=args.emulate, video=not args.no_video, progress=not args.quiet,
        seconds=args.seconds, live_port=args.live, attach=args.attach)
    try:
        res = run_walk(opts)
    finally:
        if before is not None:
            record_results(args.out, before)
    s = res.summary
    if args.json:
        print_json(s)
    else:
        for k in SUMMARY_KEYS:
            v = s[k]
            if isinstance(v, float):
                v = f"{v:.6g}"
            elif isinstance(v, list):
                v = "[" + ", ".join(f"{x:.6g}" for x in v) + "]"
            print(f"{k:30s} {v}")
        d = s["details"]
        if d["fall"]:
            print(f"{'fall':30s} at {d['fall']['time_s']:.2f} s: {d['fall']['why']}")
        for t in d["supervisor_trips"]:
            print(f"{'supervisor trip':30s} {t['time_s']:.3f} s {t['reason']}: {t['detail']} "
                  f"-> {t['action']}")
        if args.out:
            print(f"{'output':30s} {args.out}/summary.json" + (
                "" if s.get("artefacts", {}).get("mp4") else
                f" (MP4 skipped: {s.get('artefacts', {}).get('mp4_skipped')})"))
    return 1 if s["fell"] else 0


def register(groups: dict) -> None:
    p = groups[""].add_parser(
        "walk", help="the main job: walk the virtual robot and judge the run",
        description="Plan a gait (aaubot.gait), run it on the virtual AAU-BOT1 under control "
                    "strategy B (EPOS position loops, torso LQG, ZMP PI; seed 7.3) or A "
                    "(full-model LQG, seed 7.2), and print the summary (also DIR/summary.json "
                    "with the Fig. 8.2/8.3 plots, walk.mcap and walk.mp4 when --out is given). "
                    "Exit code 1 when the robot falls.")
    p.add_argument("--gait", default="static",
                   help="static, dynamic, or any gait preset name / TOML path (default "
                        "static); tests: stand, step-<joint>-<deg>[@<s>] (a step on one "
                        "joint at 2 s, or at <s>), "
                        "sway-<deg> (both legs lean sideways, the ankle-roll step with both feet "
                        "down); run length --seconds (default 10 s)")
    p.add_argument("--steps", type=int_in(0, 10_000), default=4,
                   help="full steps between start and stop (default 4)")
    p.add_argument("--strategy", choices=["B", "A"], default="B", help="control strategy")
    p.add_argument("--push", action="append", metavar="IMPULSE@TIME[:DIR]",
                   help="horizontal impulse on the torso, N s at s (DIR x, -x, y, -y or degrees "
                        "from +x; default x); repeatable")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override any configuration value: control.<section>.<key>, "
                        "sim.<key> (masses, friction, noise, gains), gait.<parameter>, "
                        "walk.<key>, robot.limits (Table 5.3 reading: kinematic or "
                        "literal); repeatable")
    p.add_argument("--backend", choices=["sim", "platform"], default="sim",
                   help="sim: the in-process virtual robot (default); platform: the "
                        "hardware platform's shared-memory robot I/O")
    p.add_argument("--emulate", action="store_true",
                   help="with --backend platform: drivers talk to the device emulators")
    p.add_argument("--attach", default=None, metavar="SHM_NAME",
                   help="with --backend platform: walk on a platform that is already up "
                        "(`aaubot platform up ...` prints its shared memory "
                        "/dev/shm/aaubot-SHM_NAME); it must be homed")
    p.add_argument("--seconds", type=float_in(0.0, 1e6, lo_open=True), default=None,
                   help="stop after this much simulated time in s (default: the whole gait)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="write summary.json, plots, walk.mcap and walk.mp4 here (a new or "
                        "empty folder; --force replaces earlier results)")
    p.add_argument("--force", action="store_true",
                   help="with --out: replace the files of an earlier run in DIR")
    p.add_argument("--no-video", action="store_true", help="skip the MP4")
    p.add_argument("--live", type=port_number, nargs="?", const=8765, default=None,
                   metavar="PORT",
                   help="while the walk runs, serve its channels (those of walk.mcap, "
                        "25 Hz of simulated time) on the Foxglove WebSocket protocol at "
                        "ws://127.0.0.1:PORT (default 8765; 0: any free port)")
    p.add_argument("--video-size", default=None, metavar="WxH",
                   help="MP4 resolution in pixels (default 640x480, walk.video_width/height)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_walk)


__all__ = ["SUMMARY_KEYS", "register"]
