"""``aaubot platform ...`` subcommands.

Each platform area adds its commands from one ``_register_<area>(groups)`` function called
by :func:`register`.  ``aaubot platform decode <device>`` is shared: get its subparsers
with :func:`decode_subparsers` and add a device (``can`` is here; ``fts`` and ``imu``
belong to the serial devices).
"""

from __future__ import annotations

import argparse
import json
import sys

from aaubot.cli_types import float_in, int_in, output_file
from aaubot.errors import ConfigError


def register(groups: dict[str, argparse._SubParsersAction]) -> None:
    _register_can(groups)
    from aaubot.platform.serial.commands import register_serial  # serial devices' commands
    register_serial(groups)
    from aaubot.platform.up import register_core  # shared memory, servers: `platform up`
    register_core(groups)
    from aaubot.platform.emulate import register_emulate  # the stand-in robot
    register_emulate(groups)
    from aaubot.platform.probe import register_probe  # first contact: scan, compare
    register_probe(groups)


def decode_subparsers(groups: dict[str, argparse._SubParsersAction]) \
        -> argparse._SubParsersAction:
    """The ``aaubot platform decode`` device subparsers (created on first use, per parser:
    kept in ``groups`` itself, so building a second parser in one process works)."""
    key = "platform decode"
    if key not in groups:
        p = groups["platform"].add_parser(
            "decode", help="decode a raw device capture (stdin) to JSON lines",
            description="Decode raw bytes from stdin to JSON lines; every bad frame is "
                        "reported with its offset.  Exit 0 when all errors were "
                        "recoverable, 2 when the input is unusable.")
        groups[key] = p.add_subparsers(dest="device", metavar="DEVICE", required=True)
    return groups[key]


# ---- CAN / EPOS --------------------------------------------------------------------------

def _rate(text: str) -> float:
    """A cycle rate in Hz: finite, > 0 and at most 10 kHz (10x the EPOS's 1 ms regulator)."""
    return float_in(0.0, 10_000.0, lo_open=True)(text)


PLAN_NAMES = ("all", "position_velocity", "seed")
"""The names of :data:`aaubot.platform.can.plan.PRESETS` (not imported at start-up; a test
checks they agree)."""


def _plan_args(p: argparse.ArgumentParser, default_plan: str = "seed") -> None:
    p.add_argument("--plan", default=default_plan, choices=PLAN_NAMES,
                   help="TxPDO plan: seed = all three Table J.7 TxPDOs per amplifier; all = "
                        "every measurement once (0x180+0x280); position_velocity = 0x180 "
                        f"only (current and potentiometer off). Default {default_plan}")
    p.add_argument("--mode", default="position",
                   choices=["position", "velocity", "current", "profile_position",
                            "strategy_b", "strategy_a"],
                   help="command mode(s): Tables J.2 (position), J.1 (velocity), J.3 "
                        "(current); profile_position uses J.2 with two control words; "
                        "strategy_b / strategy_a: the per-motor modes of that controller's "
                        "default configuration (B: posture masters velocity, dual-joint "
                        "slaves and torso current; A: all current). Default position")


def strategy_modes(name: str) -> tuple:
    """Per-motor modes (23, Table K.1) the default configuration of control strategy
    ``"B"`` or ``"A"`` commands (from the controller's own defaults, aaubot.control)."""
    from aaubot.control.config import load_defaults
    from aaubot.robot.wiring import N_MOTORS
    from aaubot.robotio.interface import AmplifierMode

    if name == "A":  # strategy A: full-model LQG, every motor current (seed 7.2)
        return (AmplifierMode.CURRENT,) * N_MOTORS
    from aaubot.control.posture import PostureConfig, PostureController
    from aaubot.control.strategy_b import TORSO_MOTORS

    cfg = load_defaults()
    posture = PostureController(PostureConfig.from_dict(cfg["posture"], cfg["load_sharing"]),
                                float(cfg["loop"]["period_s"]))
    modes = posture.mode.copy()
    if cfg["torso"]["enabled"]:
        modes[TORSO_MOTORS] = int(AmplifierMode.CURRENT)
    return tuple(AmplifierMode(int(m)) for m in modes)


def _plan_of(args):
    from aaubot.platform.can.plan import PdoPlan
    from aaubot.robotio.interface import AmplifierMode

    if args.mode.startswith("strategy_"):
        plan = PdoPlan.preset(args.plan, strategy_modes(args.mode[-1].upper()))
        return plan
    return PdoPlan.preset(args.plan, AmplifierMode[args.mode.upper()])


def _register_can(groups: dict[str, argparse._SubParsersAction]) -> None:
    platform = groups["platform"]

    p = platform.add_parser(
        "bus-budget", help="CAN bus budget of the PDO plan (seed eq. 3.1, bit level)",
        description="Frames and worst-case bits per cycle on each of the five CAN buses "
                    "(CAN 2.0A at 1 Mbit/s, worst-case bit stuffing, 3-bit interframe space) "
                    "and the highest rate the busiest bus admits.")
    p.add_argument("--rate", type=_rate, default=250.0, metavar="HZ",
                   help="cycle rate in Hz (default 250, seed 3.1)")
    _plan_args(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_bus_budget)

    p = platform.add_parser(
        "selftest", help="CAN throughput test of seed App. I on the emulated platform",
        description="The seed's App. I test: 23 emulated EPOS amplifiers on five bit-timed "
                    "CAN buses, configured by the real driver; a ramp on the left arm; "
                    "counts lost or repeated samples and measures the loop period.")
    p.add_argument("--emulate", action="store_true",
                   help="run against emulated devices (required: no robot here)")
    p.add_argument("--seconds", type=float_in(0.0, 3600.0, lo_open=True), default=5.0, metavar="S",
                   help="test duration in s (default 5; the seed ran 20)")
    p.add_argument("--rate", type=_rate, default=250.0, metavar="HZ",
                   help="cycle rate in Hz (default 250)")
    _plan_args(p)
    p.add_argument("--simulated-time", action="store_true",
                   help="run the buses in simulated time (deterministic, no loop timing)")
    p.add_argument("--busy-core", action="store_true",
                   help="keep a CPU-bound child process running during the test")
    p.add_argument("--transport", default="inprocess", choices=["inprocess", "hub"],
                   help="inprocess: buses, emulators and driver in one process (exact bus "
                        "timing); hub: buses and emulators in a hub process on 127.0.0.1 TCP, "
                        "the driver in this one (host latency counts)")
    p.add_argument("--watchdog-cycles", type=int_in(0, 1_000_000), default=5, metavar="N",
                   help="cycles without a node's TxPDO before the safe state (default 5; 0 "
                        "= off, to measure an overfull plan's losses to the end)")
    p.add_argument("--epos-latency-us", type=float_in(0.0, 1e6), default=0.0, metavar="US",
                   help="assumed EPOS delay from SYNC to its TxPDOs, microseconds (default 0)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_selftest)

    p = decode_subparsers(groups).add_parser(
        "can", help="CAN capture: candump -L text or CANBITS1 bit-level capture",
        description="Decode a CAN capture from stdin: candump -L lines '(t) canN ID#DATA', or "
                    "a bit-level capture (header CANBITS1 + u32 bit rate + bus levels, MSB "
                    "first).  Frames are named with the PDO plan (seed App. J, K).")
    p.add_argument("--format", default="auto", choices=["auto", "candump", "bits"],
                   help="capture format (default: detected from the header)")
    _plan_args(p)
    p.set_defaults(func=_cmd_decode_can)

    p = platform.add_parser(
        "capture-can", help="record an emulated CAN bus to a capture file",
        description="Run the emulated platform in simulated time and write what crossed one "
                    "bus as candump -L text or as a CANBITS1 bit-level capture.")
    p.add_argument("--bus", type=int, default=2, choices=[1, 2, 3, 4, 5],
                   help="which bus (Table K.1; default 2, the left arm's)")
    p.add_argument("--cycles", type=int_in(1, 10_000_000), default=10,
                   help="cycles to record (default 10)")
    p.add_argument("--rate", type=_rate, default=250.0, metavar="HZ")
    p.add_argument("--format", default="candump", choices=["candump", "bits"])
    p.add_argument("--output", "-o", required=True, type=output_file,
                   help="capture file to write")
    _plan_args(p)
    p.set_defaults(func=_cmd_capture_can)


def _cmd_bus_budget(args) -> int:
    from aaubot.cli import print_json

    plan = _plan_of(args)
    budgets = plan.budget(args.rate)
    out = {"rate_hz": args.rate, "bitrate_bps": budgets[0].bitrate_bps,
           "plan": plan.describe(),
           "buses": [b.to_json() for b in budgets],
           "max_rate_hz": round(plan.max_rate_hz(), 3),
           "fits": all(b.occupancy_fraction <= 1.0 for b in budgets),
           "seed_eq_3_1_ms": 1.5,
           "note": "worst-case stuffing floor((34 + 8n - 1) / 4) per frame, 3-bit IFS "
                   "included; max_rate_hz = bit rate / worst-case bits of the busiest bus"}
    if args.json:
        print_json(out)
        return 0
    print(f"PDO plan {plan.name} ({plan.describe()['mode']} mode"
          f"{': ' + str(plan.describe()['motor_modes']) if plan.uniform_mode is None else ''}"
          f") at {args.rate:g} Hz, "
          f"1 Mbit/s, worst-case stuffing:")
    for b in budgets:
        print(f"  bus {b.bus}: {b.frames_per_cycle:3d} frames, {b.bits_per_cycle_worst:5d} bits "
              f"({b.bus_time_worst_s * 1e3:.3f} ms) = {b.occupancy_fraction * 100:5.1f} % of "
              "the cycle")
    print(f"  max rate {plan.max_rate_hz():.1f} Hz; switched off: "
          f"{', '.join(plan.describe()['switched_off']) or 'nothing'}")
    return 0


def _cmd_selftest(args) -> int:
    from aaubot.cli import print_json
    from aaubot.platform.can.selftest import selftest
    from aaubot.platform.serial.commands import register_selftest_serial

    register_selftest_serial()
    if not args.emulate:
        raise ConfigError("no robot attached: run the self-test with --emulate")
    report = selftest(args.seconds, args.rate, _plan_of(args), realtime=not args.simulated_time,
                      busy_core=args.busy_core,
                      sync_response_delay_s=args.epos_latency_us * 1e-6,
                      transport=args.transport, watchdog_cycles=args.watchdog_cycles)
    if args.json:
        print_json(report)
    else:
        def ms(v):
            return "n/a" if v is None else f"{v:.3f} ms"

        print(f"{report['can_buses']} CAN buses, {report['amplifiers']} amplifiers, "
              f"{report['cycles']} cycles at {args.rate:g} Hz (plan {args.plan})")
        print(f"  lost samples {report['lost_samples']} of {report['samples']} "
              f"({report['lost_samples_fraction'] * 100:.2f} %), left arm repeated "
              f"{report['left_arm_repeated_fraction'] * 100:.2f} %")
        print(f"  loop period p99 {ms(report['loop_period_p99_ms'])}, jitter p99 "
              f"{ms(report['loop_jitter_p99_ms'])}")
        for f in report["faults"]:
            print(f"  fault: {f['detail']}")
    return 0 if not report["faults"] else 1


def _cmd_decode_can(args) -> int:
    from aaubot.platform.can.capture import decode_capture

    data = sys.stdin.buffer.read()
    records, summary = decode_capture(data, args.format, _plan_of(args))
    out = sys.stdout
    for rec in records:
        out.write(json.dumps(rec, allow_nan=False) + "\n")
    out.write(json.dumps(summary.to_json()) + "\n")
    out.flush()
    if not summary.usable:
        why = "no CAN frame could be decoded" if summary.frames == 0 else \
            "the capture header is unusable"
        print(f"aaubot: error: unusable CAN capture: {why}", file=sys.stderr)
        return 2
    return 0


def _cmd_capture_can(args) -> int:
    from aaubot.platform.can.capture import bits_of_frames, format_candump, pack_bits
    from aaubot.platform.can.selftest import EmulatedCanPlatform, run_throughput_test

    if args.cycles < 1:
        raise ConfigError("--cycles must be >= 1")
    plan = _plan_of(args)
    platform = EmulatedCanPlatform(plan, args.rate, realtime=False, buses=(args.bus,),
                                   trace=True)
    try:
        platform.bring_up()
        trace = platform.system.buses[args.bus].trace
        trace.clear()
        run_throughput_test(platform, args.cycles)
        records = list(trace)
    finally:
        platform.close()
    t0 = records[0].t_start_s if records else 0.0
    if args.format == "candump":
        text = format_candump((r.t_end_s - t0, f"can{args.bus}", r.arbitration_id, r.data)
                              for r in records)
        payload = text.encode()
    else:
        payload = pack_bits(bits_of_frames((r.t_start_s - t0, r.arbitration_id, r.data)
                                           for r in records))
    try:
        with open(args.output, "wb") as fh:
            fh.write(payload)
    except OSError as exc:
        raise ConfigError(f"cannot write {args.output}: {exc}") from exc
    print(f"wrote {len(records)} frames of bus {args.bus} to {args.output} ({args.format})")
    return 0
