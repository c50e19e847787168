"""``aaubot platform up``: start the whole platform, show its status, stop it cleanly.

On device arguments (``--can N=<interface>:<channel>`` x5, ``--fts PORT`` x6, ``--imu PORT``
or ``--devices-file F``) it starts the CAN server, the RS485 and IMU servers on them, homes
the encoders from the potentiometers (``--robot-config``, default the checked-in
robot.toml) and then runs as on the robot; the first JSON line gives ``homing`` (``homed``,
``joint_rad``: 19 angles, null for the toes).  ``--emulate`` starts the stand-in robot
(``aaubot platform emulate`` as a process of its own) and then exactly that hardware path
on its device file; with ``--mirror-port`` also the TCP mirror; every second it prints
each server's state and rate and each device group's rate and watchdog health.  Ctrl-C,
SIGTERM, SIGHUP or ``--seconds`` shut it down with the amplifiers disabled; ``--estop-at
T`` triggers the emergency stop (quick stop of every amplifier, latched) T seconds in.  The
final report (last line; with ``--json`` one JSON document) gives ``amplifiers_enabled_at_exit``,
``safe_state_reason``, ``shutdown`` (clean, fault or signal) and, with ``--estop-at``,
``estop_latency_cycles``.  The exit code is 1 if a fault or the emergency stop put the
platform into its safe state (the report names it) and 0 otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from pathlib import Path

from aaubot.cli_types import nonnegative_float, port_number, positive_float, seed_int
from aaubot.errors import ConfigError

__all__ = ["register_core", "run_up"]

_KINDS = {"epos": 0, "fts": 1, "imu": 2}


def _unplug_arg(text: str) -> tuple[str, int, float]:
    try:
        what, at = text.split("@")
        kind, _, index = what.partition(":")
        if kind not in _KINDS:
            raise ValueError
        return kind, int(index or 0), float(at)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--unplug {text!r}: expected KIND:INDEX@SECONDS, KIND one of epos (motor index "
            "0..22), fts (amplifier 0..5, Table 4.1 order), imu") from None


def register_core(groups: dict[str, argparse._SubParsersAction]) -> None:
    p = groups["platform"].add_parser(
        "up", help="start the platform (emulated devices, drivers, servers, mirror)",
        description=__doc__.split("\n\n")[1])
    p.add_argument("--emulate", action="store_true",
                   help="start the stand-in robot (`aaubot platform emulate`: the virtual "
                        "robot behind emulated devices, its own process) and run the platform "
                        "on its device file; fault injection with --unplug")
    from aaubot.platform.devices import add_device_arguments

    add_device_arguments(p)
    p.add_argument("--robot-config", type=Path, default=None, metavar="TOML",
                   help="robot configuration (wiring, signs, potentiometer calibration; "
                        "default: the checked-in robot.toml)")
    p.add_argument("--read-window", type=positive_float, default=None, metavar="S",
                   help="how long a cycle waits for the amplifiers' TxPDOs, s (default: the "
                        "bus time of real amplifiers; with --emulate 0.25, 2 with "
                        "--lockstep: the loopback hub of `platform emulate` needs them)")
    p.add_argument("--commissioning", type=Path, default=None, metavar="JSON",
                   help="the amplifiers' SDO commissioning (0x60FB "
                        "position, 0x60F9 velocity regulator, 0x6065 following-error window) "
                        "as Commissioning JSON; default seed Table 7.1, V2, 2000 qc")
    p.add_argument("--lockstep", action="store_true",
                   help="cycle only when an attached controller has "
                        "sent the cycle's command (reproducible runs on a stand-in robot); "
                        "the robot runs in real time (default)")
    p.add_argument("--seconds", type=positive_float, default=None, metavar="S",
                   help="run S seconds, then shut down (default: until Ctrl-C, SIGTERM or "
                        "SIGHUP)")
    p.add_argument("--estop-at", type=nonnegative_float, default=None, metavar="T",
                   help="emergency stop T seconds after start: control word quick stop to "
                        "every amplifier, latched (the report gives estop_latency_cycles)")
    p.add_argument("--mirror-port", type=port_number, default=None, metavar="PORT",
                   help="serve the read-only TCP mirror on 127.0.0.1:PORT (0: any port)")
    p.add_argument("--mode", default="position",
                   choices=["position", "velocity", "current", "profile_position"],
                   help="command mode of every amplifier (Tables J.1-J.3). Default position")
    p.add_argument("--unplug", type=_unplug_arg, action="append", default=[],
                   metavar="KIND:INDEX@S",
                   help="with --emulate, fault injection: the stand-in pulls a device's "
                        "cable S seconds after start")
    p.add_argument("--seed", type=seed_int, default=0,
                   help="with --emulate: the stand-in's noise seed")
    p.add_argument("--can-transport", default="hub", choices=["hub", "inprocess"],
                   help="kept for scripts: the stand-in robot of --emulate always hosts its "
                        "five buses as the loopback CAN hub (127.0.0.1 TCP, bit-timed) and "
                        "the CAN server reaches them as on the robot; 'inprocess' (the CAN "
                        "server inside the emulation, before issue 16) is refused")
    p.add_argument("--live", type=port_number, nargs="?", const=8765, default=None,
                   metavar="PORT",
                   help="serve the platform's channels (encoders, currents, FTS, IMU, /tf of "
                        "the joints; 25 Hz) on the Foxglove WebSocket protocol at "
                        "ws://127.0.0.1:PORT while it runs (default 8765; 0: any free port)")
    p.add_argument("--mcap", type=Path, default=None, metavar="FILE",
                   help="record the same channels (25 Hz of wall time) to an MCAP file")
    p.add_argument("--json", action="store_true", help="print status and report as JSON")
    p.set_defaults(func=_cmd_up, json_stream=True)  # --json: one document per line


def _summary(status: dict) -> str:
    parts = [f"cycle {status['cycle']} t={status['time_s']:.2f}s"]
    for name, s in status["servers"].items():
        if name in ("supervisor", "controller"):
            continue
        parts.append(f"{name}:{s['state']} {s['rate_hz']:.0f}Hz")
    for group, devs in status["devices"].items():
        health = {}
        for d in devs:
            health[d["health"]] = health.get(d["health"], 0) + 1
        rates = [d["rate_hz"] for d in devs if d["health"] != "unknown"]
        rate = f" {min(rates):.0f}-{max(rates):.0f}Hz" if rates else ""
        parts.append(f"{group}[{','.join(f'{k}={v}' for k, v in sorted(health.items()))}"
                     f"{rate}]")
    if status["safe_state"]:
        parts.append(status["servers"].get("can", {}).get("message", "SAFE STATE"))
    return "  ".join(parts)


class _Stop(Exception):
    """SIGTERM / SIGHUP: leave the run loop the way Ctrl-C does."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _raise_stop(signum, _frame) -> None:
    raise _Stop(signum)


def _install_stop_handlers() -> dict:
    """SIGTERM and SIGHUP raise :class:`_Stop` in the main thread (previous handlers are
    returned for :func:`_restore_handlers`); elsewhere nothing is installed."""
    old = {}
    try:
        for sig in (signal.SIGTERM, signal.SIGHUP):
            old[sig] = signal.signal(sig, _raise_stop)
    except ValueError:  # not the main thread
        pass
    return old


def _restore_handlers(old: dict) -> None:
    for sig, handler in old.items():
        signal.signal(sig, handler)


def run_up(seconds: float | None, mirror_port: int | None, mode: str, seed: int,
           unplug: list[tuple[str, int, float]], as_json: bool, out=None,
           estop_at: float | None = None,
           live_port: int | None = None, mcap_path: Path | None = None, devices=None,
           robot_config: Path | None = None, read_window_s: float | None = None,
           lockstep: bool = False, name: str | None = None, commissioning=None) -> int:
    """``devices``: a :class:`~aaubot.platform.devices.DeviceArgs` (the hardware path);
    None: the stand-in robot (:class:`~aaubot.platform.standin.EmulatedPlatform`), then the
    same hardware path on its device file."""
    out = sys.stdout if out is None else out
    handlers = _install_stop_handlers()
    try:
        return _run_up(seconds, mirror_port, mode, seed, unplug, as_json, out, estop_at,
                       live_port, mcap_path, devices, robot_config, read_window_s, lockstep,
                       name, commissioning)
    finally:
        _restore_handlers(handlers)


def _run_up(seconds, mirror_port, mode, seed, unplug, as_json, out, estop_at,
            live_port=None, mcap_path=None, devices=None, robot_config=None,
            read_window_s=None, lockstep=False, name=None, commissioning=None) -> int:
    from aaubot.platform.robotio import PlatformConfig
    from aaubot.platform.servers.supervisor import Platform
    from aaubot.platform.shm.layout import DeviceKind
    from aaubot.robotio.interface import AmplifierMode

    config = PlatformConfig(name=name, mode=AmplifierMode[mode.upper()], lockstep=lockstep,
                            mirror_port=mirror_port, seed=seed, commissioning=commissioning)
    stopped_by: str | None = None
    try:
        if robot_config is not None:  # refuse a bad file before any process starts
            from aaubot.platform.config import load_config

            load_config(robot_config)
        if devices is None:
            from aaubot.platform.standin import EmulatedPlatform

            plat = EmulatedPlatform.start(config, robot_config_path=None if robot_config
                                          is None else str(robot_config),
                                          read_window_s=read_window_s)
        else:
            plat = Platform.start_hardware(
                devices, config, None if robot_config is None else str(robot_config),
                read_window_s, hub_token=devices.hub_token)
    except (KeyboardInterrupt, _Stop) as exc:  # start-up cleaned up after itself
        why = "SIGINT" if isinstance(exc, KeyboardInterrupt) else str(exc)
        print(f"aaubot: {why} during start-up: stopped", file=sys.stderr)
        return 130 if isinstance(exc, KeyboardInterrupt) else 128 + exc.signum
    live = None
    if live_port is not None or mcap_path is not None:
        from aaubot.viz.live import PlatformLiveView, open_live

        try:
            live = PlatformLiveView(open_live(live_port, config.period_s, "aaubot platform",
                                              mcap_path))
        except BaseException:
            plat.close()
            raise
    t0 = time.monotonic()
    pending = sorted(unplug, key=lambda u: u[2])
    faults: list[str] = []
    dead: list[str] = []
    estop_pending = estop_at is not None
    report: dict = {}
    try:
        try:
            shm = f"/dev/shm/aaubot-{plat.name}"
            homing = plat.homing()
            if as_json:  # one JSON document per line, this one first
                print(json.dumps({"event": "up", "shared_memory": shm, "name": plat.name,
                                  "pid": os.getpid(), "homing": homing,
                                  "mirror": list(plat.mirror_address or ()) or None}),
                      file=out, flush=True)
            else:
                if plat.mirror_address:
                    print(f"mirror on {plat.mirror_address[0]}:{plat.mirror_address[1]}",
                          file=out)
                print(_homing_line(homing), file=out)
                print(f"platform up (shared memory {shm}); Ctrl-C stops", file=out,
                      flush=True)
            next_print = t0 + 1.0
            while seconds is None or time.monotonic() - t0 < seconds:
                now = time.monotonic()
                while pending and now - t0 >= pending[0][2]:
                    kind, index, _ = pending.pop(0)
                    plat.unplug(DeviceKind(_KINDS[kind]), index)
                if estop_pending and now - t0 >= estop_at:
                    estop_pending = False
                    plat.emergency_stop(f"--estop-at {estop_at:g} s")
                if now >= next_print:
                    status = plat.status()
                    _emit(out, json.dumps(status) if as_json else _summary(status))
                    if status["safe_state"] and not faults:
                        faults.append(status["servers"].get("can", {}).get("message", ""))
                    next_print += 1.0
                dead = plat.dead_children()
                if dead:
                    faults.extend(dead)
                    break
                if live is not None:
                    live.poll(plat.segment)
                time.sleep(0.02)
        except KeyboardInterrupt:
            stopped_by = "SIGINT"
        except _Stop as exc:
            stopped_by = str(exc)
        if stopped_by is not None and not as_json:
            print(f"{stopped_by}: shutting down", file=out, flush=True)
    finally:
        # a second signal during the orderly shutdown must not cut it short
        ignored = _ignore_signals()
        try:
            try:
                if live is not None:
                    live.close()
            finally:
                report = plat.close()
        finally:
            _restore_handlers(ignored)
    final = final_report(report, faults, stopped_by, seconds, estop_at)
    final["homing"] = report.get("homing")
    if as_json:
        print(json.dumps(final), file=out, flush=True)
    else:
        print(f"shut down ({final['shutdown']}): amplifiers enabled at exit: "
              f"{_count(final['amplifiers_enabled_at_exit'])}; safe state: "
              f"{final['safe_state_reason']}"
              + (f"; emergency stop latency {final['estop_latency_cycles']} cycles"
                 if "estop_latency_cycles" in final else ""), file=out, flush=True)
    return 1 if final["shutdown"] == "fault" else 0


def _emit(out, line: str) -> None:
    """One line in one write: a SIGTERM (raised as :class:`_Stop` between two bytecodes)
    cannot leave a status line without its newline for the final report to follow on."""
    out.write(line + "\n")
    out.flush()


def _count(enabled) -> str:
    return "unknown (real amplifiers)" if enabled is None else str(len(enabled))


def _homing_line(homing: dict) -> str:
    import math

    if not homing["homed"]:
        return f"NOT HOMED: {homing.get('reason', '')}"
    angles = ", ".join(f"{k + 1}:{math.degrees(v):.2f}" for k, v in
                       enumerate(homing["joint_rad"]) if v is not None)
    return f"homed ({homing['source']}), joint angles deg: {angles}"


def _ignore_signals() -> dict:
    old = {}
    try:
        for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT):
            old[sig] = signal.signal(sig, signal.SIG_IGN)
    except ValueError:
        pass
    return old


def final_report(report: dict, faults: list[str], stopped_by: str | None,
                 seconds: float | None, estop_at: float | None) -> dict:
    """The last document of `platform up`: what is still powered, why the platform is in
    its safe state, how it shut down."""
    faults = [f for f in faults if f]
    estop = report.get("estop")
    can_message = report.get("servers", {}).get("can", {}).get("message", "")
    if report.get("safe_state") and not faults and (estop is None or
                                                     "EMERGENCY" not in can_message):
        faults.append(can_message)
    enabled = report.get("amplifiers_enabled_at_exit", [])
    if enabled:
        faults.append(f"{len(enabled)} amplifier(s) still enabled at exit")
    if estop is not None:
        reason = f"emergency stop ({estop['reason']})"
    elif faults:
        reason = faults[0]
        if report.get("heartbeat_disabled"):
            reason += (f"; {report['heartbeat_disabled']} amplifier(s) disabled themselves "
                       "on the master's missing heartbeat")
    elif stopped_by is not None:
        reason = f"orderly shutdown on {stopped_by}"
    else:
        reason = f"orderly shutdown after --seconds {seconds:g}" if seconds else \
            "orderly shutdown"
    shutdown = "fault" if faults or estop is not None else \
        "signal" if stopped_by is not None else "clean"
    final = {"shutdown": shutdown, "safe_state_reason": reason, "faults": faults,
             "amplifiers_enabled_at_exit": enabled,
             "heartbeat_disabled": report.get("heartbeat_disabled", 0),
             "exit_codes": report.get("exit_codes", {})}
    if estop_at is not None:
        final["estop_latency_cycles"] = None if estop is None else estop["latency_cycles"]
        final["estop"] = estop
    return final


def _cmd_up(args) -> int:
    from aaubot.platform.devices import devices_from_args

    devices = devices_from_args(args)
    if devices is not None and args.emulate:
        raise ConfigError("give either --emulate or device arguments, not both")
    if devices is None and not args.emulate:
        raise ConfigError("no devices given: --can N=<interface>:<channel> x5, --fts PORT "
                          "x6, --imu PORT (or --devices-file F), or --emulate")
    if args.can_transport != "hub":
        raise ConfigError("--can-transport inprocess is gone (issue 16): --emulate runs the "
                          "stand-in robot on the loopback CAN hub, the hardware path")
    if devices is not None and args.unplug:
        raise ConfigError("--unplug needs --emulate (the stand-in robot pulls the cable)")
    commissioning = None
    if args.commissioning is not None:
        from aaubot.platform.can.commissioning import Commissioning

        try:
            commissioning = Commissioning.from_json(args.commissioning.read_text(
                encoding="utf-8"))
        except OSError as exc:
            raise ConfigError(f"--commissioning {str(args.commissioning)!r}: "
                              f"{exc.strerror or exc}") from None
    return run_up(args.seconds, args.mirror_port, args.mode, args.seed, args.unplug, args.json,
                  estop_at=args.estop_at,
                  live_port=args.live, mcap_path=args.mcap, devices=devices,
                  robot_config=args.robot_config, read_window_s=args.read_window,
                  lockstep=args.lockstep, commissioning=commissioning)
