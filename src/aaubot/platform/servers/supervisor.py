"""The platform supervisor: creates the segment, starts every process, watches, stops.

The processes, each a separate Python program started with its device paths as arguments
(seed 4.4.2), the same on the robot and on a stand-in robot (``aaubot platform emulate``,
:mod:`aaubot.platform.standin`; the platform does not know which):

===================  ===============================================================
CAN server           sensor server 1 + actuator server on the five buses
                     (``--bus N=pcan:PCAN_USBBUS<n>``, ``aaubot-hub:...`` on a stand-in);
                     homes the encoders from the potentiometers before the enable
RS485 server         sensor server 2: six FTS amplifier drivers on their ports
IMU server           the Xsens driver on its port
mirror               read-only TCP mirror (when a port is given)
===================  ===============================================================

Shutdown (Ctrl-C, SIGTERM, SIGHUP, ``--seconds``, :meth:`Platform.close`): the CAN server
first (control word "disable voltage" on every bus), then the serial servers and the
mirror; the report says why the platform is in its safe state and when the emergency stop
was sent.  A CAN server that dies instead leaves the amplifiers to their heartbeat
consumers (they disable themselves within ``HEARTBEAT_CONSUMER_MS``).  Whether an
amplifier is still enabled only the amplifiers know (a stand-in reports it).

Emergency stop: :meth:`Platform.emergency_stop` writes a request into the segment; the CAN
server quick-stops every amplifier in the cycle it sees it and latches.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from aaubot.errors import DeviceError
from aaubot.platform.servers.watchdog import device_name
from aaubot.platform.shm.layout import (
    DEVICE_SLOTS,
    ESTOP_REASON_BYTES,
    ESTOP_REQUEST_DTYPE,
    FLAGS_DTYPE,
    DeviceHealth,
    Segment,
    ServerRole,
    ServerState,
)
from aaubot.robotio.interface import AmplifierMode

__all__ = ["LOCKSTEP_COMMAND_TIMEOUT_S", "Platform", "platform_status"]

LOCKSTEP_COMMAND_TIMEOUT_S = 60.0
"""A lockstep platform (``platform up --lockstep``, a walk's ``--emulate``): how long a
cycle waits for the attached controller's command before the safe state.  A walk attaches
before its controller's first ticks, which load numba kernels and build plan tables: at
load 12-15 on this 2-core machine that took more than the CAN server's default 5 s (`walk
--backend platform --emulate` went to its safe state at cycle 1)."""


@dataclass
class _Child:
    name: str
    role: ServerRole
    proc: subprocess.Popen
    log_path: str
    first_line: dict | None = None

    def stderr_tail(self, n: int = 5) -> str:
        try:
            with open(self.log_path, encoding="utf-8", errors="replace") as fh:
                lines = [ln.strip() for ln in fh if ln.strip()
                         and "VirtualBus was not properly" not in ln]
        except OSError:
            return ""
        return " | ".join(lines[-n:])


def stop_process(proc: subprocess.Popen, timeout_s: float) -> None:
    """SIGTERM, then SIGKILL after ``timeout_s``; one that does not die even then is left
    to its exit code (None in the report)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        try:
            proc.wait(5.0)
        except subprocess.TimeoutExpired:
            pass


def _die_with_parent() -> None:
    """Child side (Linux): SIGTERM when the supervisor dies, so no server outlives it."""
    import ctypes

    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _python_module(module: str, *args: str) -> list[str]:
    return [sys.executable, "-m", module, *args]


@dataclass
class Platform:
    """A running platform: its segment and processes."""

    name: str
    segment: Segment
    children: list[_Child] = field(default_factory=list)
    mirror_address: tuple[str, int] | None = None
    fts_paths: list[str] = field(default_factory=list)
    imu_path: str | None = None
    _closed: bool = False

    # ---- start ---------------------------------------------------------------------------
    @classmethod
    def _create(cls, config) -> Platform:
        """The platform's shared-memory segment with its start flags (enabled motors, mode,
        lockstep), no process started yet."""
        name = config.name or f"p{os.getpid()}-{time.monotonic_ns() % 100000}"
        seg = Segment.create(name, config.period_s, replace=True)
        flags = np.zeros(1, FLAGS_DTYPE)[0]
        for m in config.enable:
            flags["enable"][int(m)] = 1
        flags["mode"] = int(AmplifierMode(config.mode))
        flags["lockstep"] = int(config.lockstep)
        seg.write("flags", flags)
        return cls(name, seg)

    @classmethod
    def start_hardware(cls, devices, config, robot_config_path: str | None = None,
                       read_window_s: float | None = None, home: bool = True,
                       hub_token: str | None = None, encoders_homed: bool = False) -> Platform:
        """Start the platform on device arguments (seed 4.4.2), as on the robot:
        ``devices`` = a :class:`~aaubot.platform.probe.DeviceArgs` (five CAN buses, six FTS
        ports, the IMU port).  The CAN server homes the encoders from the potentiometers
        (``home``) with the robot configuration at ``robot_config_path`` (default: the
        checked-in one); ``encoders_homed`` (without ``home``): the position counters are
        taken as the joint angles.  ``hub_token``: the loopback hub's token (environment of
        the CAN server only)."""
        plat = cls._create(config)
        try:
            plat._start_hardware_children(config, devices, robot_config_path, read_window_s,
                                          home, hub_token, encoders_homed)
        except BaseException:
            plat.close()
            raise
        return plat

    def _start_hardware_children(self, config, devices, robot_config_path, read_window_s,
                                 home, hub_token, encoders_homed=False) -> None:
        from aaubot.platform.can.commissioning import Commissioning
        from aaubot.platform.can.hub import TOKEN_ENV

        n = self.name
        commissioning = (config.commissioning or Commissioning()).to_json()
        args = [f"--shm={n}", f"--commissioning={commissioning}",
                *[f"--bus={b}={spec}" for b, spec in sorted(devices.can.items())]]
        if home:
            args.append("--home")
        elif encoders_homed:
            args.append("--encoders-homed")
        if robot_config_path is not None:
            args.append(f"--robot-config={robot_config_path}")
        if read_window_s is not None:
            args.append(f"--read-window-s={read_window_s:g}")
        if config.lockstep:  # a stand-in: the controller's first ticks (JIT, planning) may
            args.append(f"--command-timeout-s={LOCKSTEP_COMMAND_TIMEOUT_S:g}")  # be slow
        env = {TOKEN_ENV: hub_token} if hub_token else None
        self._spawn("CAN server", ServerRole.CAN, _python_module(
            "aaubot.platform.servers.can_server", *args), False, env_extra=env)
        # the serial servers open their ports once the CAN server has homed and enabled
        # (`--after-can`): a stand-in robot's FTS and IMU emulators stream on its model
        # clock, which stands until then (the robot's own devices stream anyway; their 5 s
        # failure timer must not run out during the homing).  Started now, their imports
        # overlap the CAN server's start-up.
        self.fts_paths, self.imu_path = list(devices.fts), devices.imu
        self._start_serial_and_mirror(config, n)

    def homing(self) -> dict:
        """The segment's homing record as ``platform up`` reports it."""
        return homing_report(self.segment)

    def _spawn(self, name: str, role: ServerRole, cmd: list[str], first_line: bool,
               env_extra: dict[str, str] | None = None) -> _Child:
        fd, log_path = tempfile.mkstemp(prefix=f"aaubot-{name}-", suffix=".log")
        env = dict(os.environ)
        env.setdefault("PYTHONUNBUFFERED", "1")
        env.update(env_extra or {})
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE if first_line else subprocess.DEVNULL,
                                stderr=fd, stdin=subprocess.DEVNULL, env=env, text=True,
                                preexec_fn=_die_with_parent)
        os.close(fd)
        child = _Child(name, role, proc, log_path)
        self.children.append(child)
        return child

    def _read_first_line(self, child: _Child, timeout_s: float) -> dict:
        result: dict = {}

        def reader() -> None:
            line = child.proc.stdout.readline()
            if line:
                result.update(json.loads(line))

        t = threading.Thread(target=reader, daemon=True)
        t.start()
        t.join(timeout_s)
        if not result:
            self._startup_failure(child, timeout_s)
        child.first_line = result
        return result

    def _startup_failure(self, child: _Child, timeout_s: float) -> None:
        code = child.proc.poll()
        why = child.stderr_tail() or "no message"
        if code is None:
            raise DeviceError(f"{child.name} did not come up within {timeout_s:g} s: {why}")
        raise DeviceError(f"{child.name} stopped during start-up (exit {code}): {why}")

    def _start_serial_and_mirror(self, config, n: str) -> None:
        """The RS485 (FTS) and IMU servers on their ports (after the CAN server's start-up),
        the TCP mirror if asked, then wait until every server runs."""
        if self.fts_paths:
            self._spawn("RS485 server", ServerRole.RS485, _python_module(
                "aaubot.platform.servers.serial_servers", "fts", f"--shm={n}", "--after-can",
                *[f"--fts={p}" for p in self.fts_paths]), False)
        if self.imu_path:
            self._spawn("IMU server", ServerRole.IMU, _python_module(
                "aaubot.platform.servers.serial_servers", "imu", f"--shm={n}", "--after-can",
                f"--imu={self.imu_path}"), False)
        if config.mirror_port is not None:
            mirror = self._spawn("mirror", ServerRole.MIRROR, _python_module(
                "aaubot.platform.servers.mirror", f"--shm={n}",
                f"--port={config.mirror_port}"), True)
            addr = self._read_first_line(mirror, config.start_timeout_s)
            self.mirror_address = (addr["host"], int(addr["port"]))
        self._wait_running(config.start_timeout_s)

    def _wait_running(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        pending = {c.role: c for c in self.children}
        while pending:
            for role, child in list(pending.items()):
                rec = self.segment.read("servers", role)
                if child.proc.poll() is not None:
                    self._startup_failure(child, timeout_s)
                if ServerState(int(rec["state"])) in (ServerState.RUNNING, ServerState.FAULT) \
                        and int(rec["pid"]) > 0 and (role is not ServerRole.CAN or
                                                      b"starting" not in bytes(rec["message"])):
                    del pending[role]
            if time.monotonic() > deadline:
                child = next(iter(pending.values()))
                self._startup_failure(child, timeout_s)
            time.sleep(0.02)

    # ---- run -----------------------------------------------------------------------------
    def status(self) -> dict:
        return platform_status(self.segment, self.children)

    def emergency_stop(self, reason: str = "requested") -> None:
        """Ask the CAN server for an emergency stop (quick stop on every amplifier, latched);
        returns at once (see :meth:`estop_state`)."""
        prev = self.segment.read("estop_request", 0)
        rec = np.zeros(1, ESTOP_REQUEST_DTYPE)[0]
        rec["request"] = int(prev["request"]) + 1
        rec["stamp_ns"] = time.monotonic_ns()
        rec["reason"] = reason.encode()[:ESTOP_REASON_BYTES - 1]
        self.segment.write("estop_request", rec, 0)

    def estop_state(self) -> dict | None:
        """The latched emergency stop (reason, CAN server cycle, SYNC count) or None."""
        return estop_report(self.segment)

    def dead_children(self) -> list[str]:
        return [f"{c.name} exited ({c.proc.returncode}): {c.stderr_tail(2)}"
                for c in self.children if c.proc.poll() is not None]

    # ---- stop ----------------------------------------------------------------------------
    def close(self, timeout_s: float = 10.0) -> dict:
        """Stop every process (CAN server first) and report; unlinks the segment."""
        if self._closed:
            return {}
        self._closed = True
        report: dict = {}
        try:
            report = self.status()
        except Exception:  # noqa: BLE001 - the report is best effort
            report = {}
        order = sorted(self.children, key=lambda c: c.role is not ServerRole.CAN)
        # the CAN server first (amplifiers off), then the serial servers and the mirror
        for child in order:
            stop_process(child.proc, timeout_s)
        report["homing"] = homing_report(self.segment)
        # only the amplifiers know whether their power stages are still on (a stand-in
        # robot reports it: platform.standin); the platform cannot see them
        report["amplifiers_enabled_at_exit"] = None
        report["estop"] = estop_report(self.segment)
        report["exit_codes"] = {c.name: c.proc.returncode for c in self.children}
        for child in self.children:
            if child.proc.stdout is not None:
                child.proc.stdout.close()
            try:
                os.unlink(child.log_path)
            except OSError:
                pass
        self.segment.close()
        return report


def homing_report(segment: Segment) -> dict:
    """``homed`` and ``joint_rad`` (19, null for the toes and unhomed joints), ``source``
    (potentiometers / ideal / none) and, if not homed, ``reason``."""
    from aaubot.platform.shm.layout import HomingSource

    rec = segment.read("homing")
    q = [None if not np.isfinite(v) else round(float(v), 9) for v in rec["joint_rad"]]
    out = {"homed": bool(rec["homed"]), "joint_rad": q,
           "source": HomingSource(int(rec["source"])).name.lower()}
    reason = bytes(rec["reason"]).decode(errors="replace")
    if reason:
        out["reason"] = reason
    if rec["source"] == int(HomingSource.POTENTIOMETERS):
        out["samples"] = [int(v) for v in rec["samples"]]
        out["rejected"] = [int(v) for v in rec["rejected"]]
    return out


def estop_report(segment: Segment) -> dict | None:
    rec = segment.read("estop_state")
    if not rec["latched"]:
        return None
    return {"reason": bytes(rec["reason"]).decode(errors="replace"),
            "cycle": int(rec["cycle"]), "sync": int(rec["sync"])}


def platform_status(segment: Segment, children: list[_Child] | None = None) -> dict:
    """Per-server state and rate, per-device health and rate, cycle and safe state."""
    servers = {}
    for role in ServerRole:
        rec = segment.read("servers", role)
        if int(rec["pid"]) == 0 and int(rec["state"]) == 0:
            continue
        servers[role.name.lower()] = {
            "state": ServerState(int(rec["state"])).name.lower(),
            "rate_hz": round(float(rec["rate_hz"]), 1), "loops": int(rec["loops"]),
            "message": bytes(rec["message"]).decode(errors="replace")}
    devices: dict[str, list] = {"epos": [], "fts": [], "imu": []}
    for slot, (kind, index) in enumerate(DEVICE_SLOTS):
        rec = segment.read("devices", slot)
        devices[kind.name.lower()].append({
            "device": device_name(kind, index),
            "health": DeviceHealth(int(rec["health"])).name.lower(),
            "rate_hz": round(float(rec["rate_hz"]), 1), "samples": int(rec["samples"]),
            "lost": int(rec["lost"])})
    cyc = segment.read("cycle")
    out = {"cycle": int(cyc["cycle"]), "time_s": round(float(cyc["time_s"]), 4),
           "safe_state": bool(cyc["safe_state"]), "servers": servers, "devices": devices}
    if children is not None:
        dead = [f"{c.name} exited ({c.proc.returncode})" for c in children
                if c.proc.poll() is not None]
        if dead:
            out["dead_processes"] = dead
    return out
