"""``aaubot platform emulate``: the stand-in robot as its own process.

The virtual robot behind 23 EPOS emulators on the loopback CAN hub (five bit-timed buses,
127.0.0.1 TCP, token-guarded), six Lorenz FTS amplifier emulators and one Xsens emulator
on pseudo-terminals.  It shares nothing with the platform but these devices: no shared
memory, so ``platform up`` / ``probe`` on its device file run exactly the hardware path.

At power-up it behaves like the robot (:mod:`aaubot.platform.servers.powerup`): the
encoders count from 0 at a non-zero pose, the potentiometers have a hidden zero offset and
gain error per joint, noise and an optional drift.  The virtual robot advances one control
period per SYNC on the buses (lockstep with the drivers): it stands still until a
CAN server cycles.

``--devices-file F`` (JSON, mode 0600) gets the device arguments a platform needs:
``{"can": {"1": "aaubot-hub:127.0.0.1:<port>/1", ...}, "fts": [6 pty paths], "imu": pty,
"can_hub_token": hex}``; the token is what a hub client must present (env
``AAUBOT_CAN_HUB_TOKEN``; ``platform up --devices-file`` passes it on).  ``--truth-file T``
gets the stand-in's power-up truth for tests: ``joint_rad`` (19, null for the toes, the
layout of ``platform up``'s ``homing.joint_rad``) and the hidden potentiometer errors.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import sys
import threading
import time
from pathlib import Path

__all__ = ["run_emulate", "write_private_json"]

log = logging.getLogger(__name__)


def write_private_json(path: Path, doc: dict) -> None:
    """Write ``doc`` to ``path`` atomically, readable by the owner only (it may hold the
    hub token)."""
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=1)
    os.replace(tmp, path)


def run_emulate(devices_file: Path, truth_file: Path | None, seed: int, period_s: float,
                q0_deg: list[float] | None, powerup, seconds: float | None = None,
                ready=None, sim_spec: str | None = None, report_file: Path | None = None,
                control: bool = False) -> int:
    """Run the stand-in robot until SIGTERM / SIGINT (or ``seconds``).

    ``powerup``: a :class:`~aaubot.platform.servers.powerup.PowerUpModel`, or None for
    encoders that count from joint zero and the virtual robot's own potentiometers (a
    robot homed before; ``--ideal``).  ``control``: read commands on stdin, one a line
    (``unplug KIND INDEX``: pull a device's cable; ``view``: answer one JSON line with the
    devices' view, :meth:`LockstepEmulation.view`).  ``report_file``: the devices' view at
    exit (amplifiers still enabled, heartbeat and quick-stop records), written after the
    amplifiers had their time to hear the platform's last frames."""

    from aaubot.platform.can.epos_emulator import node_transmitter
    from aaubot.platform.can.hub import CanHub
    from aaubot.platform.can.simbus import SimCanEndpoint
    from aaubot.platform.servers.emulation import LockstepEmulation, build_robot
    from aaubot.robot.joints import TOES, Joint

    robot = build_robot(seed, period_s, q0_deg, sim_spec)
    hub = CanHub(tuple(range(1, 6))).start()  # Table K.1: five buses
    buses = {n: SimCanEndpoint(sim, "epos", fifo=False, transmitter_of=node_transmitter,
                               queue_messages=False)
             for n, sim in hub.system.buses.items()}
    emu = LockstepEmulation(buses, robot, serial=True, serial_lockstep=True, powerup=powerup)
    out_lock = threading.Lock()

    def say(doc: dict) -> None:
        with out_lock:
            print(json.dumps(doc), flush=True)

    try:
        q = robot.ground_truth().joint_position_rad
        devices = {"can": {str(n): f"aaubot-hub:127.0.0.1:{hub.port}/{n}" for n in range(1, 6)},
                   "fts": emu.fts_paths, "imu": emu.imu_path, "can_hub_token": hub.token_hex,
                   "pid": os.getpid()}
        if truth_file is not None:
            write_private_json(truth_file, {
                "joint_rad": [None if j in TOES else float(q[j.index]) for j in Joint],
                "period_s": period_s,
                "powerup": None if powerup is None else powerup.describe()})
        write_private_json(devices_file, devices)
        thread = threading.Thread(target=emu.run, name="emulation", daemon=True)
        thread.start()
        stopping: list[int] = []  # the signal handler only appends: Event.set() there
        if threading.current_thread() is threading.main_thread():  # can deadlock on the
            signal.signal(signal.SIGTERM, lambda s, f: stopping.append(s))  # lock wait()
            signal.signal(signal.SIGINT, lambda s, f: stopping.append(s))  # holds
        if control:
            threading.Thread(target=_control_loop, args=(emu, say), name="control",
                             daemon=True).start()
        if ready is not None:
            ready(devices)
        t0 = time.monotonic()
        while not stopping and thread.is_alive():
            if seconds is not None and time.monotonic() - t0 >= seconds:
                break
            time.sleep(0.02)
        _await_disabled(emu)
        emu.stop()
        thread.join(2.0)
        view = emu.view()
        enabled = [k for k, (e, p) in enumerate(zip(view["drive_enabled"],
                                                     view["node_present"], strict=True))
                   if e and p]
        if report_file is not None:
            write_private_json(report_file, {**view, "amplifiers_enabled": enabled,
                                             "syncs": emu.syncs,
                                             "fault_log": emu.fault_log})
        say({"event": "stopped", "model_time_s": round(emu.model_time_s, 6),
             "syncs": emu.syncs, "amplifiers_enabled": len(enabled)})
        return 0
    finally:
        emu.stop()
        emu.close()
        for b in buses.values():
            b.shutdown()
        hub.close()
        for path in (devices_file,):
            try:
                os.unlink(path)
            except OSError:
                pass


def _await_disabled(emu) -> None:
    """At the stop: the platform's last control words (disable) may still be on their way
    through the hub, and a master that died leaves it to the heartbeat consumers: wait for
    every present amplifier to be off, at most 1 s + the consumer time."""
    from aaubot.platform.can.epos_driver import HEARTBEAT_CONSUMER_MS

    deadline = time.monotonic() + 1.0 + HEARTBEAT_CONSUMER_MS / 1000.0
    while time.monotonic() < deadline and any(
            e.enabled for e in emu.emulators.values() if e.network is not None):
        time.sleep(0.01)


def _control_loop(emu, say) -> None:
    """The stand-in's control channel (stdin, one command a line); every command is run in
    the emulation's thread and answered with one JSON line."""
    from aaubot.platform.shm.layout import DeviceKind

    for line in sys.stdin:
        words = line.split()
        if not words:
            continue
        try:
            if words[0] == "unplug" and len(words) == 3:
                kind, index = DeviceKind[words[1].upper()], int(words[2])
                count = {DeviceKind.EPOS: len(emu.emulators),
                         DeviceKind.FTS: len(emu.fts_emulators), DeviceKind.IMU: 1}[kind]
                if not 0 <= index < count:
                    raise ValueError(f"{line.strip()} (index 0..{count - 1})")
                emu.request(lambda e, k=kind, i=index: (
                    e.unplug(k, i), say({"event": "unplugged", "kind": k.name.lower(),
                                         "index": i})))
            elif words[0] == "view" and len(words) == 1:
                emu.request(lambda e: say({"event": "view", **e.view()}))
            elif words[0] == "time" and len(words) == 1:  # cheap: no ground truth
                emu.request(lambda e: say({"event": "time", "time_s": e.model_time_s,
                                           "steps": e.steps, "syncs": e.syncs}))
            else:
                raise ValueError(line.strip())
        except (KeyError, ValueError, IndexError) as exc:
            say({"event": "error", "error": f"unknown command {exc}"})


def main(argv: list[str] | None = None) -> int:
    """``python -m aaubot.platform.emulate`` = ``aaubot platform emulate``."""
    from aaubot.cli import main as cli_main

    return cli_main(["platform", "emulate", *(sys.argv[1:] if argv is None else argv)])


def parse_drift(items: list[str]):
    """``["12=0.5", ...]`` (joint number = deg/s) -> 19 drift rates."""
    import numpy as np

    from aaubot.errors import ConfigError
    from aaubot.robot.joints import ACTUATED, Joint

    rates = np.zeros(19)
    for item in items:
        joint, sep, rate = item.partition("=")
        try:
            j = Joint.parse(joint.strip())
            r = float(rate)
        except (ValueError, KeyError):
            raise ConfigError(f"--pot-drift {item!r}: expected JOINT=DEG_PER_S") from None
        if not sep or j not in ACTUATED or not np.isfinite(r) or abs(r) > 100:
            raise ConfigError(f"--pot-drift {item!r}: expected an actuated joint = a rate "
                              "within +-100 deg/s")
        rates[j.index] = r
    return rates


if __name__ == "__main__":
    sys.exit(main())


def register_emulate(groups) -> None:
    from aaubot.cli_types import nonnegative_float, output_file, positive_float, seed_int

    p = groups["platform"].add_parser(
        "emulate", help="the stand-in robot as its own process (EPOS on the loopback CAN hub, "
                        "FTS and IMU on ptys); writes the device arguments to a file",
        description=__doc__.split("\n\n")[1])
    p.add_argument("--devices-file", type=output_file, required=True, metavar="F",
                   help="write the device arguments here (JSON: can, fts, imu; mode 0600; "
                        "removed at exit)")
    p.add_argument("--truth-file", type=output_file, default=None, metavar="T",
                   help="write the true power-up joint angles (joint_rad, 19, rad, null for "
                        "the toes) and the hidden potentiometer errors here (for tests)")
    p.add_argument("--seed", type=seed_int, default=0,
                   help="seed of the virtual robot's noise and of the hidden errors")
    p.add_argument("--q0-deg", default=None, metavar="A,B,...",
                   help="power-up pose: 19 joint angles in deg (seed order; default the "
                        "virtual robot's standing pose)")
    p.add_argument("--gait", default=None, metavar="PRESET",  # None: see _q0_of
                   help="power-up pose: the first pose of this gait's walk (as `aaubot walk "
                        "--gait PRESET` starts); default: static's (the walk's default), "
                        "unless --q0-deg is given")
    p.add_argument("--pot-offset-rms", type=nonnegative_float, default=20.0, metavar="STEPS",
                   help="spread of the potentiometers' hidden zero offsets, ADC steps "
                        "(0.098 deg each; default 20)")
    p.add_argument("--pot-gain-rms", type=nonnegative_float, default=0.01, metavar="FRACTION",
                   help="spread of the hidden relative gain errors (default 0.01)")
    p.add_argument("--pot-noise", type=nonnegative_float, default=1.0, metavar="STEPS",
                   help="potentiometer noise per reading, ADC steps RMS (default 1)")
    p.add_argument("--pot-drift", action="append", default=[], metavar="JOINT=DEG_PER_S",
                   help="drift of one joint's potentiometer, deg per s of model time "
                        "(repeatable; default none)")
    p.add_argument("--sim-spec", default=None, metavar="FILE",
                   help="the virtual robot (SimSpec JSON: SimConfig, description, floor "
                        "friction, as a walk's --backend platform --emulate passes it); "
                        "default: SimConfig(seed=--seed)")
    p.add_argument("--period", type=positive_float, default=0.004, metavar="S",
                   help="model time per SYNC, s (the platform's control period; default "
                        "0.004, seed 250 Hz)")
    p.add_argument("--seconds", type=positive_float, default=None, metavar="S",
                   help="stop after S s of wall time (default: until SIGTERM / Ctrl-C)")
    p.add_argument("--ideal", action="store_true",
                   help="no power-up imperfections: the encoders count from joint zero (as "
                        "if homed before) and the potentiometers are the virtual robot's")
    p.add_argument("--report-file", type=output_file, default=None, metavar="R",
                   help="at exit, write the devices' view here (JSON: amplifiers_enabled "
                        "(motor indices), heartbeat_disables, quick_stop_sync per amplifier, "
                        "the ground truth)")
    p.add_argument("--control", action="store_true",
                   help="take commands on stdin, one a line: `unplug KIND INDEX` (KIND epos "
                        "0..22, fts 0..5, imu 0), `view` (one JSON line with the devices' "
                        "view and the ground truth), `time` (model time, steps, SYNCs)")
    p.set_defaults(func=_cmd_emulate)


def _q0_of(args) -> list[float] | None:
    import numpy as np

    from aaubot.errors import ConfigError

    if args.q0_deg is None and args.gait is None:
        args.gait = "static"  # the walk's default gait: a non-zero pose (knees bent)
    if args.q0_deg is not None and args.gait is not None:
        raise ConfigError("give --q0-deg or --gait, not both")
    if args.q0_deg is not None:
        try:
            q = [float(v) for v in args.q0_deg.split(",")]
        except ValueError:
            raise ConfigError("--q0-deg: 19 comma-separated numbers (deg)") from None
        if len(q) != 19 or not all(np.isfinite(q)):
            raise ConfigError(f"--q0-deg: 19 finite angles (deg), got {len(q)}")
        return q
    if args.gait is not None:
        from aaubot.walk.config import build_tree
        from aaubot.walk.runner import plan_reference

        tree = build_tree({})
        ref, _ = plan_reference(tree, args.gait, 1)
        return [float(v) for v in np.degrees(ref.q_rad[0])]
    return None


def _cmd_emulate(args) -> int:
    from aaubot.platform.servers.powerup import PowerUpModel

    model = None if args.ideal else PowerUpModel(
        seed=args.seed, zero_offset_steps_rms=args.pot_offset_rms,
        gain_error_rms=args.pot_gain_rms, noise_steps_rms=args.pot_noise,
        drift_deg_per_s=parse_drift(args.pot_drift))
    q0 = _q0_of(args)

    def ready(devices: dict) -> None:
        print(json.dumps({"event": "ready", "devices_file": str(args.devices_file),
                          "pid": os.getpid()}), flush=True)

    return run_emulate(Path(args.devices_file), None if args.truth_file is None else
                       Path(args.truth_file), args.seed, args.period, q0, model,
                       args.seconds, ready, args.sim_spec,
                       None if args.report_file is None else Path(args.report_file),
                       args.control)
