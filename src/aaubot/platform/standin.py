"""The emulated platform: the stand-in robot and the platform on its device file.

``aaubot platform up --emulate`` and ``open_platform(emulate=True)`` (``aaubot walk
--backend platform --emulate``) start the stand-in robot (:mod:`aaubot.platform.emulate`,
the program ``aaubot platform emulate`` runs) as a process of its own, wait for its device
file and start the platform on it with :meth:`Platform.start_hardware
<aaubot.platform.servers.supervisor.Platform.start_hardware>`: the same processes,
arguments and start-up as on the robot.  Nothing of the platform knows it is emulated.

What only the devices can know comes from the stand-in, never from the platform's shared
memory: faults are injected through its control channel (its stdin: ``unplug KIND INDEX``),
the ground truth and the amplifiers' state through ``view``, and at exit its report (the
amplifiers still enabled, the heartbeat consumers that switched a power stage off, the SYNC
count at each amplifier's quick stop), which :meth:`EmulatedPlatform.close` merges into the
platform's shutdown report as ``amplifiers_enabled_at_exit``, ``heartbeat_disabled`` and the
emergency stop's ``latency_cycles``.  The stand-in stops after the platform has shut down.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from aaubot.errors import DeviceError

__all__ = ["EmulatedPlatform", "StandIn"]


class StandIn:
    """``aaubot platform emulate --control`` in a child process: its device arguments,
    control channel and exit report.  ``args``: the stand-in's options (``--seed``,
    ``--q0-deg``, ``--sim-spec``, ``--ideal``, the potentiometer model ...)."""

    def __init__(self, args: list[str], start_timeout_s: float = 60.0):
        from aaubot.platform.servers.supervisor import _die_with_parent

        self._dir = tempfile.mkdtemp(prefix="aaubot-standin-")
        self.devices_file = Path(self._dir) / "devices.json"
        self.report_file = Path(self._dir) / "report.json"
        self.log_path = Path(self._dir) / "stand-in.log"
        env = dict(os.environ)
        env.setdefault("PYTHONUNBUFFERED", "1")
        with open(self.log_path, "w", encoding="utf-8") as log:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "aaubot.platform.emulate", "--devices-file",
                 str(self.devices_file), "--report-file", str(self.report_file), "--control",
                 *args], stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=log, text=True,
                env=env, preexec_fn=_die_with_parent)
        self._lock = threading.Lock()
        self._replies: list[dict] = []
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read, name="stand-in", daemon=True)
        self._reader.start()
        try:
            self._await("ready", start_timeout_s)
        except BaseException:
            self.close()
            raise
        self.devices_doc = json.loads(self.devices_file.read_text(encoding="utf-8"))

    def _read(self) -> None:
        for line in self.proc.stdout:
            try:
                doc = json.loads(line)
            except json.JSONDecodeError:
                continue
            with self._cond:
                self._replies.append(doc)
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def _await(self, event: str, timeout_s: float) -> dict:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                for k, doc in enumerate(self._replies):
                    if doc.get("event") in (event, "error"):
                        del self._replies[k]
                        if doc["event"] == "error":
                            raise DeviceError(f"stand-in robot: {doc['error']}")
                        return doc
                left = deadline - time.monotonic()
                if self.proc.poll() is not None and not self._reader.is_alive():
                    raise DeviceError(f"the stand-in robot stopped (exit "
                                      f"{self.proc.returncode}): {self.stderr_tail()}")
                if left <= 0:
                    raise DeviceError(f"the stand-in robot gave no {event!r} within "
                                      f"{timeout_s:g} s: {self.stderr_tail()}")
                self._cond.wait(min(left, 0.2))

    def stderr_tail(self, n: int = 5) -> str:
        try:
            lines = [ln.strip() for ln in self.log_path.read_text(errors="replace")
                     .splitlines() if ln.strip()]
        except OSError:
            return ""
        return " | ".join(lines[-n:]) or "no message"

    def devices(self):
        """The device arguments (:class:`~aaubot.platform.devices.DeviceArgs`)."""
        from aaubot.platform.devices import DeviceArgs
        from aaubot.platform.servers.canbus import parse_bus_specs

        doc = self.devices_doc
        return DeviceArgs(parse_bus_specs([f"{k}={v}" for k, v in doc["can"].items()]),
                          tuple(doc["fts"]), doc["imu"], doc["can_hub_token"])

    def _send(self, line: str) -> None:
        with self._lock:
            self.proc.stdin.write(line + "\n")
            self.proc.stdin.flush()

    def unplug(self, kind: str, index: int, timeout_s: float = 10.0) -> None:
        """Pull a device's cable (``kind``: epos, fts, imu): an EPOS leaves its bus, an FTS
        or IMU port closes."""
        self._send(f"unplug {kind} {index}")
        self._await("unplugged", timeout_s)

    def view(self, timeout_s: float = 10.0) -> dict:
        """The devices' view now: ground truth (``time_s``, ``steps``, ``joint_position_rad``,
        ``base_position_m`` ...), ``drive_enabled``, ``node_present``, ``quick_stop_sync``,
        ``heartbeat_disables`` per amplifier (numpy arrays for the lists)."""
        self._send("view")
        doc = self._await("view", timeout_s)
        return {k: np.asarray(v) if isinstance(v, list) else v for k, v in doc.items()}

    def model_time(self, timeout_s: float = 10.0) -> dict:
        """``time_s`` (the virtual robot's model time), ``steps``, ``syncs``."""
        self._send("time")
        return self._await("time", timeout_s)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def close(self, timeout_s: float = 30.0) -> dict | None:
        """Stop the stand-in (SIGTERM) and return its exit report (None if it wrote none)."""
        from aaubot.platform.servers.supervisor import stop_process

        stop_process(self.proc, timeout_s)
        self._reader.join(2.0)
        for f in (self.proc.stdin, self.proc.stdout):
            try:
                f.close()
            except OSError:
                pass
        try:
            report = json.loads(self.report_file.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            report = None
        shutil.rmtree(self._dir, ignore_errors=True)
        return report


def stand_in_args(config, ideal: bool, temp_files: list[str]) -> list[str]:
    """The stand-in's options for a :class:`~aaubot.platform.robotio.PlatformConfig`:
    its seed, period, initial pose (``q0_deg``; None: zero with ``ideal``, else the stand-in's
    default, the first pose of the ``static`` gait) and virtual robot (``config.sim``,
    written to a temporary SimSpec file listed in ``temp_files``); ``ideal``: encoders from
    joint zero (else the potentiometers of the checked-in calibration: no hidden offset or
    gain error, their noise)."""
    args = [f"--seed={config.seed}", f"--period={config.period_s:.12g}"]
    q0 = config.q0_deg
    if q0 is None and ideal:  # the virtual robot's default pose, as in process
        q0 = (0.0,) * 19
    if q0 is not None:  # else the stand-in's: a standing pose well inside Table 5.3 (the
        # zero pose has the knees at their stop: the potentiometer watch would cut)
        args.append("--q0-deg=" + ",".join(f"{v:.17g}" for v in q0))
    if config.sim is not None:
        fd, path = tempfile.mkstemp(prefix="aaubot-sim-", suffix=".json")
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(config.sim.to_json())
        temp_files.append(path)
        args.append(f"--sim-spec={path}")
    if ideal:
        args.append("--ideal")
    else:
        args += ["--pot-offset-rms=0", "--pot-gain-rms=0"]
    return args


class EmulatedPlatform:
    """A stand-in robot and the platform started on its device file (hardware path).
    Everything but :meth:`unplug`, :meth:`emulation` and :meth:`close` is the
    :class:`~aaubot.platform.servers.supervisor.Platform`'s."""

    def __init__(self, stand_in: StandIn, platform, temp_files: list[str]):
        self.stand_in = stand_in
        self.platform = platform
        self._temp_files = temp_files
        self._closed = False

    @classmethod
    def start(cls, config, ideal: bool = False, robot_config_path: str | None = None,
              read_window_s: float | None = None) -> EmulatedPlatform:
        """``ideal``: the stand-in's encoders count from joint zero and the platform takes
        them as homed (``Platform.start_hardware(encoders_homed=True)``: no homing
        error, for runs compared with the in-process robot); otherwise the platform homes
        from the potentiometers as on the robot."""
        from dataclasses import replace

        from aaubot.platform.can.commissioning import commissioning_from_amplifier
        from aaubot.platform.servers.can_server import CanServerConfig
        from aaubot.platform.servers.supervisor import Platform

        temp: list[str] = []
        stand_in = None
        try:
            stand_in = StandIn(stand_in_args(config, ideal, temp), config.start_timeout_s)
            if config.commissioning is None and config.sim is not None:
                # the amplifiers get what the simulation runs (0x60FB, 0x60F9 by SDO)
                config = replace(config, commissioning=commissioning_from_amplifier(
                    config.sim.config.amplifier))
            if read_window_s is None:  # the loopback hub answers later than real buses
                c = CanServerConfig()
                read_window_s = c.lockstep_read_window_s if config.lockstep else \
                    c.emulated_read_window_s
            devices = stand_in.devices()
            plat = Platform.start_hardware(devices, config, robot_config_path, read_window_s,
                                           home=not ideal, hub_token=devices.hub_token,
                                           encoders_homed=ideal)
        except BaseException:
            if stand_in is not None:
                stand_in.close()
            _remove(temp)
            raise
        return cls(stand_in, plat, temp)

    def __getattr__(self, name: str):
        return getattr(self.platform, name)

    def unplug(self, kind, index: int) -> None:
        """Fault injection: the stand-in pulls a device's cable (``kind`` a
        :class:`~aaubot.platform.shm.layout.DeviceKind` or its name)."""
        self.stand_in.unplug(getattr(kind, "name", str(kind)).lower(), int(index))

    def emulation(self) -> dict:
        """The stand-in's view now (:meth:`StandIn.view`)."""
        return self.stand_in.view()

    def status(self) -> dict:
        """The platform's status with the stand-in's model time (``emulation_time_s``)."""
        out = self.platform.status()
        if self.stand_in.alive():
            out["emulation_time_s"] = round(float(self.stand_in.model_time()["time_s"]), 4)
        return out

    def dead_children(self) -> list[str]:
        dead = self.platform.dead_children()
        if not self.stand_in.alive():
            dead.append(f"stand-in robot exited ({self.stand_in.proc.returncode}): "
                        f"{self.stand_in.stderr_tail(2)}")
        return dead

    def close(self, timeout_s: float = 10.0) -> dict:
        """The platform first (amplifiers disabled), then the stand-in; the report is the
        platform's with the devices' view merged in."""
        if self._closed:
            return {}
        self._closed = True
        try:
            report = self.platform.close(timeout_s)
        finally:
            view = self.stand_in.close()
            _remove(self._temp_files)
        merge_stand_in_report(report, view)
        return report


def merge_stand_in_report(report: dict, view: dict | None) -> None:
    """``amplifiers_enabled_at_exit`` (names), ``heartbeat_disabled`` (amplifiers that
    switched off on the master's missing heartbeat) and the emergency stop's
    ``amplifiers_quick_stopped`` / ``latency_cycles`` (the most SYNCs an amplifier saw
    between the CAN server's quick stop and its own) from the stand-in's exit report."""
    from aaubot.platform.servers.watchdog import device_name
    from aaubot.platform.shm.layout import DeviceKind

    if view is None:  # the stand-in died: nobody saw the power stages
        report["amplifiers_enabled_at_exit"] = None
        return
    report["amplifiers_enabled_at_exit"] = [device_name(DeviceKind.EPOS, k)
                                            for k in view["amplifiers_enabled"]]
    report["heartbeat_disabled"] = int(np.count_nonzero(view["heartbeat_disables"]))
    estop = report.get("estop")
    if estop is not None:
        stopped = [int(v) for v in view["quick_stop_sync"] if v >= 0]
        estop["amplifiers_quick_stopped"] = len(stopped)
        estop["latency_cycles"] = max(stopped) - estop["sync"] if stopped else None
    report["stand_in"] = {"model_time_s": view.get("time_s"), "syncs": view.get("syncs"),
                          "faults": view.get("fault_log", [])}


def _remove(paths: list[str]) -> None:
    for p in paths:
        try:
            os.unlink(p)
        except OSError:
            pass
