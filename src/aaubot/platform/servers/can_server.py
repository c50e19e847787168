"""Sensor server 1 and the actuator server around one EPOS driver (seed 4.4, 4.5).

The seed ran them as two programs on the PEAK driver; here both sit on one
:class:`~aaubot.platform.can.epos_driver.EposDriver`, because one CANopen master owns the
five buses and the cycle orders their traffic (deviation M3): each cycle

1. SYNC on all five buses, the TxPDOs of Table J.7 come back (``driver.begin_cycle`` /
   ``wait_samples`` / ``end_cycle``);
2. **sensor server 1** puts every amplifier's newest sample into the ``epos`` block and
   the cycle counter into ``cycle`` (sequence-locked records), and updates each EPOS
   health record (the watchdog);
3. the watchdog looks at every other device's health record: an FTS or IMU that FAILED or
   is DISCONNECTED puts the driver into its safe state (all amplifiers disabled);
4. **the actuator server** takes the newest command set from the ring buffer (seed 4.5:
   head != tail; otherwise it sleeps 50 us and looks again, until the cycle's command
   deadline) and the driver routes it to the five buses (the RxPDOs of Tables J.1-J.3
   for each bus and the control word J.4).

Error control: the CAN server is the CANopen master whose heartbeat every amplifier
consumes (:mod:`~aaubot.platform.can.epos_driver`): produced from the cycle thread, in its
waits too, so a killed or wedged server leaves every amplifier disabled within
``HEARTBEAT_CONSUMER_MS`` (docs/platform.md).  Emergency stop: a request in the segment's
``estop_request`` records (supervisor / controller) is seen at the start of each cycle and
in every wait; the driver then sends "quick stop" on all five buses at once and latches it
(``estop_state`` record, ``cycle.safe_state``).

Real time: one cycle per period on the monotonic clock; the command deadline leaves the
command frames their bus time (``driver.command_reserve_s``).  Lockstep (``--lockstep``, a
stand-in robot with a controller attached): no clock; the actuator server waits until the
controller's command for this cycle is in the ring, the read window is wide (a slow
stand-in is not a lost sample), and a cycle is published once the serial servers have
published twice after the amplifiers' answers (:meth:`CanServer._await_serial`).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import threading
import time
from dataclasses import dataclass

import can
import numpy as np

from aaubot.errors import AaubotError, DeviceError
from aaubot.platform.can.epos_driver import DriverConfig, DriverFault, EposDriver, FaultReason
from aaubot.platform.can.plan import Measurement as CanMeasurement
from aaubot.platform.can.plan import PdoPlan
from aaubot.platform.can.units import joint_units, pot_angle_of_mv
from aaubot.platform.servers.watchdog import MissCounter, platform_problems, write_device
from aaubot.platform.shm.layout import (
    ACTUATOR_DTYPE,
    CYCLE_DTYPE,
    EPOS_DTYPE,
    ESTOP_REASON_BYTES,
    ESTOP_SOURCE_NAMES,
    ESTOP_SOURCES,
    ESTOP_STATE_DTYPE,
    SAFE_STATE_REASONS,
    SERVER_DTYPE,
    DeviceHealth,
    DeviceKind,
    Measurement,
    Segment,
    ServerRole,
    ServerState,
    device_slot,
)
from aaubot.platform.shm.ring import CommandRingReader, RingCommand, poll_interval_s
from aaubot.robot.wiring import MOTORS_BY_INDEX, N_MOTORS
from aaubot.robotio.interface import AmplifierMode

__all__ = ["CanServer", "CanServerConfig", "plan_from_flags", "main"]

log = logging.getLogger(__name__)
_UNITS = [joint_units(m.joint) for m in MOTORS_BY_INDEX]
_SEED_TO_CAN = {Measurement.ENCODER: CanMeasurement.POSITION,
                Measurement.VELOCITY: CanMeasurement.VELOCITY,
                Measurement.CURRENT: CanMeasurement.CURRENT,
                Measurement.POTENTIOMETER: CanMeasurement.ABSOLUTE}
RING_POLL_S = 50e-6  # seed 4.5.2: "sleeps for 50 us"
SERIAL_CATCH_UP_S = 1.0
"""Lockstep: how long a cycle waits for the serial servers' next two publications."""


def plan_from_flags(flags: np.void) -> PdoPlan:
    """The PDO plan carrying exactly the enabled EPOS measurements (seed 4.2: switching a
    measurement off lowers the bus load) in the flags' command mode."""
    wanted = {c for s, c in _SEED_TO_CAN.items() if flags["enable"][s]}
    if not wanted:
        wanted = {CanMeasurement.POSITION}  # the watchdog needs one TxPDO per node
    return PdoPlan.for_measurements(wanted, AmplifierMode(int(flags["mode"])))


@dataclass(frozen=True)
class CanServerConfig:
    # lockstep: how long a cycle waits for TxPDOs; a stand-in answers a SYNC only once the
    # serial drivers have read its frames (emulation.SERIAL_WAIT_S = 1 s at most)
    lockstep_read_window_s: float = 2.0
    emulated_read_window_s: float = 0.25  # emulation without lockstep (`platform up`)
    lockstep_command_timeout_s: float = 5.0  # lockstep: controller silent -> safe state
    watchdog_cycles: int = 5  # consecutive cycles without a node's TxPDO -> FAILED
    command_margin_s: float = 0.0003  # real time: command deadline before the reserve


class CanServer:
    """The CAN side of the platform on an attached segment and opened buses."""

    def __init__(self, segment: Segment, buses: dict[int, can.BusABC],
                 config: CanServerConfig | None = None, commissioning=None,
                 robot_config=None, home: bool = False, read_window_s: float | None = None,
                 encoders_homed: bool = False):
        """``robot_config``: a :class:`~aaubot.platform.config.RobotConfig` (potentiometer
        calibration of the published absolute angles, homing and watch settings);
        ``home``: home the encoders from the potentiometers at start-up and watch them
        while running (the robot; :mod:`aaubot.platform.homing`, :mod:`.watch`);
        ``read_window_s``: how long a cycle waits for its TxPDOs (default: the bus time of
        real amplifiers; a slow transport such as the loopback hub needs more);
        ``encoders_homed``: without ``home``, take the amplifiers' position counters as
        joint angles (homed before, the amplifiers not power-cycled since; a stand-in whose
        encoders count from joint zero): the homing record says homed, source ideal."""
        self.segment = segment
        self.config = config or CanServerConfig()
        self.robot_config = robot_config
        self.home = home
        self.encoders_homed = encoders_homed and not home
        self.homing = None
        self.pot_watch = None  # the encoder-potentiometer watch (homed platforms)
        self.watch_trip = None
        flags = segment.read("flags")
        self.lockstep = bool(flags["lockstep"])
        # A stand-in's devices answer when its emulation gets to it, not within the bus
        # time of real amplifiers: with a given read window (or in lockstep) a cycle waits
        # for its TxPDOs and the rate is what the stand-in sustains, <= 1 / period (M6).
        self.wide_window = self.lockstep
        self.plan = plan_from_flags(flags)
        self.period_s = segment.period_s
        self.read_window_s = self.config.lockstep_read_window_s if self.lockstep else \
            self.config.emulated_read_window_s
        if read_window_s is not None:
            self.wide_window = True
            self.read_window_s = max(read_window_s, self.read_window_s) if self.lockstep \
                else read_window_s
        rate = 1.0 / (self.read_window_s if self.wide_window else self.period_s)
        from aaubot.platform.can.commissioning import Commissioning

        self.commissioning = commissioning or Commissioning()
        c = self.commissioning
        self.driver = EposDriver(buses, DriverConfig(
            plan=self.plan, rate_hz=rate, watchdog_cycles=self.config.watchdog_cycles,
            gains=c.position_gains, velocity_gains=c.velocity_gains,
            max_following_error_qc=c.max_following_error_qc), on_fault=self._on_fault)
        self.ring = CommandRingReader(segment)
        self.watch = MissCounter(N_MOTORS, self.config.watchdog_cycles)
        self.active = np.zeros(N_MOTORS, dtype=bool)
        for m in self.driver.motors:
            self.active[m.index] = True
        self.actuator = np.zeros(1, ACTUATOR_DTYPE)[0]
        self.cycle = 0
        self.fault: str | None = None
        self._stop = threading.Event()
        self._last_command: RingCommand | None = None
        self._rate_t0 = time.monotonic()
        self._rate_n = 0
        self.rate_hz = 0.0
        self._estop_seen = [int(segment.read("estop_request", k)["request"])
                            for k in range(ESTOP_SOURCES)]
        self._pots = None if robot_config is None else \
            [robot_config.pot(m.joint) for m in MOTORS_BY_INDEX]
        self._status("starting")

    # ---- reporting ---------------------------------------------------------------------
    def _status(self, message: str, state: ServerState | None = None) -> None:
        rec = np.zeros(1, SERVER_DTYPE)[0]
        rec["pid"] = os.getpid()
        rec["heartbeat_ns"] = time.monotonic_ns()
        rec["loops"] = self.cycle
        rec["rate_hz"] = self.rate_hz
        if state is None:
            state = ServerState.FAULT if self.driver.safe else ServerState.RUNNING
        rec["state"] = int(state)
        rec["message"] = message.encode()[:159]
        self.segment.write("servers", rec, ServerRole.CAN)

    def _on_fault(self, fault: DriverFault) -> None:
        self.fault = fault.detail
        log.error("CAN server: safe state: %s", fault.detail)

    # ---- start-up ----------------------------------------------------------------------
    def start(self) -> None:
        """Configure every amplifier by SDO and enable them (DeviceError names the node);
        the master's heartbeat runs from the first frame on (a restart on amplifiers that
        still consume the previous master's heartbeat)."""
        self.driver.begin_startup_heartbeat()
        self.driver.configure()
        if self.home:
            self._home()
        self.driver.start()
        if not self.home:
            self._write_homing_ideal()
        self._status(f"amplifiers enabled (holding in {self.plan.position_mode.name.lower()} "
                     f"mode, plan {self.plan.name})", ServerState.RUNNING)

    def _home(self) -> None:
        from aaubot.platform.config import default_config
        from aaubot.platform.homing import HomingError, home_driver
        from aaubot.platform.watch import PotWatch

        cfg = self.robot_config or default_config()
        self._status("homing from the potentiometers", ServerState.STARTING)
        try:
            self.homing = home_driver(self.driver, cfg)
        except HomingError as exc:
            self._write_homing(False, np.full(19, np.nan), str(exc), {})
            raise
        self._write_homing(True, self.homing.joint_rad, "", self.homing.readings)
        if self.segment.read("flags")["enable"][int(Measurement.POTENTIOMETER)]:
            self.pot_watch = PotWatch(cfg, joint_units)
        else:
            log.warning("CAN server: potentiometer measurement off: no encoder-potentiometer "
                        "watch")

    def _write_homing(self, homed: bool, joint_rad, reason: str, readings) -> None:
        from aaubot.platform.shm.layout import HOMING_DTYPE, HOMING_REASON_BYTES, HomingSource

        rec = np.zeros(1, HOMING_DTYPE)[0]
        rec["stamp_ns"] = time.monotonic_ns()
        rec["homed"] = int(homed)
        rec["source"] = int(HomingSource.POTENTIOMETERS if homed and self.home else
                            HomingSource.IDEAL if homed else HomingSource.NONE)
        rec["joint_rad"] = joint_rad
        rec["sigma_steps"] = np.nan
        for j, r in readings.items():
            rec["sigma_steps"][j.index] = r.sigma_steps
            rec["samples"][j.index] = r.samples
            rec["rejected"][j.index] = r.rejected
        rec["reason"] = reason.encode()[:HOMING_REASON_BYTES - 1]
        self.segment.write("homing", rec)

    def _write_homing_ideal(self) -> None:
        """Without homing: with ``encoders_homed`` the position counters are the joint
        angles -- homed (source ideal); otherwise not homed."""
        q = np.full(19, np.nan)
        if self.encoders_homed:
            for m in self.driver.motors:
                if m.unit == 1:
                    q[m.joint.index] = _UNITS[m.index].position_rad(
                        int(self.driver.position_qc[m.index]))
            self._write_homing(True, q, "", {})
        else:
            self._write_homing(False, q, "not homed: the CAN server ran without --home "
                                         "or --encoders-homed", {})

    def _watch(self, fresh: np.ndarray) -> None:
        trip = self.pot_watch.update(self.driver.position_qc, self.driver.pot_mv, fresh)
        if trip is None or self.watch_trip is not None:
            return
        self.watch_trip = trip
        log.error("CAN server: %s", trip.detail)
        if trip.layer == 3:
            self.emergency_stop(trip.detail)
        else:
            self.driver.enter_safe_state(DriverFault(FaultReason.ENCODER_POTENTIOMETER,
                                                     trip.detail))

    # ---- one cycle ---------------------------------------------------------------------
    def _publish(self, record) -> None:
        d = self.driver
        now = time.monotonic_ns()
        fresh = record.fresh & self.active
        self.watch.update(fresh, self.active)
        epos = np.zeros(1, EPOS_DTYPE)[0]
        epos["cycle"] = self.cycle
        epos["stamp_ns"] = now
        mot = epos["motor"]
        mot["position_qc"] = d.position_qc
        mot["velocity_rpm"] = d.velocity_rpm
        mot["current_ma"] = d.current_ma
        mot["pot_mv"] = d.pot_mv
        for k, u in enumerate(_UNITS):
            mot["position_rad"][k] = u.position_rad(int(d.position_qc[k]))
            mot["velocity_rad_s"][k] = u.velocity_rad_s(int(d.velocity_rpm[k]))
            mot["current_a"][k] = u.current_a(int(d.current_ma[k]))
            mot["absolute_rad"][k] = pot_angle_of_mv(int(d.pot_mv[k])) if self._pots is None \
                else self._pots[k].angle_rad_of_mv(int(d.pot_mv[k]))
        mot["sequence"] = self.watch.samples
        mot["stamp_ns"] = self.watch.last_ns
        mot["fresh"] = fresh
        mot["fault"] = d.amplifier_fault
        self.segment.write("epos", epos)
        for k in range(N_MOTORS):
            write_device(self.segment, device_slot(DeviceKind.EPOS, k), self.watch.health(k)
                         if self.active[k] else DeviceHealth.UNKNOWN,
                         int(self.watch.samples[k]), int(self.watch.lost[k]),
                         int(self.watch.last_ns[k]), float(self.watch.rate_hz[k]))
        # the cycle record last: whoever sees cycle k (or its safe state) finds cycle k's
        # device health (the unplug test read the health of the cycle before, once)
        self._write_cycle(now)

    def _write_cycle(self, now_ns: int) -> None:
        cyc = np.zeros(1, CYCLE_DTYPE)[0]
        cyc["cycle"] = self.cycle
        cyc["stamp_ns"] = now_ns
        cyc["time_s"] = (self.cycle - 1) * self.period_s if self.cycle else 0.0
        cyc["period_s"] = self.period_s
        cyc["lockstep"] = self.lockstep
        cyc["safe_state"] = self.driver.safe or self.driver.estop is not None
        cyc["mode"] = int(self.plan.position_mode)  # per-motor modes: the command ring
        if self.driver.safe and self.driver.faults:
            cyc["fault"] = SAFE_STATE_REASONS.index(self.driver.faults[0].reason.value)
        elif self.driver.estop is not None:
            cyc["fault"] = SAFE_STATE_REASONS.index(FaultReason.EMERGENCY_STOP.value)
        if self.driver.estop is not None and not self.driver.safe:
            self._status(f"EMERGENCY STOP: {self.driver.estop}")
        elif cyc["safe_state"] and self.driver.faults:
            # the reason first: whoever sees safe_state finds why in the status message
            self._status(f"SAFE STATE: {self.fault or self.driver.faults[0].detail}")
        self.segment.write("cycle", cyc)

    # ---- emergency stop --------------------------------------------------------------
    def check_estop(self) -> bool:
        """Latch an emergency stop requested in the segment (any source); True if one is
        latched."""
        if self.driver.estop is not None:
            return True
        for k in range(ESTOP_SOURCES):
            req = self.segment.read("estop_request", k)
            if int(req["request"]) > self._estop_seen[k]:
                self._estop_seen[k] = int(req["request"])
                why = bytes(req["reason"]).decode(errors="replace") or "no reason given"
                self.emergency_stop(f"{ESTOP_SOURCE_NAMES[k]}: {why}")
                return True
        return False

    def emergency_stop(self, reason: str) -> None:
        """Quick stop on every bus now (latched); recorded in ``estop_state``."""
        if not self.driver.emergency_stop(reason):
            return
        rec = np.zeros(1, ESTOP_STATE_DTYPE)[0]
        rec["latched"] = 1
        rec["cycle"] = self.cycle
        rec["sync"] = self.driver.estop_sync or 0
        rec["stamp_ns"] = time.monotonic_ns()
        rec["reason"] = reason.encode()[:ESTOP_REASON_BYTES - 1]
        self.segment.write("estop_state", rec)
        self._write_cycle(time.monotonic_ns())

    def _command_wait(self, deadline: float | None) -> RingCommand | None:
        """Actuator server: the newest command, waiting (lockstep) for this cycle's.  It
        looks every 50 us (seed 4.5.2); in lockstep, while the controller computes, 10 times
        per elapsed time, at most every ms (the 50-us polling cost the stand-in's processes
        CPU they need)."""
        newest = None
        t0 = time.monotonic()
        while True:
            self.driver.heartbeat()
            if self.check_estop():
                return None
            cmd = self.ring.take_newest()
            if cmd is not None:
                self.actuator["skipped"] += cmd.skipped
                newest = cmd
                if cmd.for_cycle >= self.cycle:
                    return newest
            if deadline is None:
                return newest
            _, pid, _ = self.ring.head()
            if self.lockstep and pid == 0 and newest is None:
                return None  # controller gone and nothing left to send
            if time.monotonic() > deadline:
                if self.lockstep and pid != 0:
                    self.driver.enter_safe_state(DriverFault(
                        FaultReason.DEVICE_SILENT, f"controller (pid {pid}) sent no command "
                        f"for cycle {self.cycle} within "
                        f"{self.config.lockstep_command_timeout_s:g} s"))
                return newest
            time.sleep(RING_POLL_S if not self.lockstep else
                       poll_interval_s(RING_POLL_S, time.monotonic() - t0))

    def _apply(self, cmd: RingCommand) -> None:
        c = cmd.command
        modes = np.asarray(c.mode).astype(int)
        if np.all(modes == int(AmplifierMode.DISABLED)):
            if not self.driver.disabled:  # an orderly stop, not a fault
                self.driver.disable_all()
                self._status("amplifiers disabled on the controller's command")
            self.actuator["applied_number"] = cmd.number
            self.actuator["applied_cycle"] = self.cycle
            return
        accepted = {int(m) for m in self.plan.accepted_modes}
        if not all(int(m) in accepted for m in modes):
            self.actuator["rejected"] += 1
            return
        if self.driver.disabled:
            self.driver.enable_all()
        try:
            self.driver.set_command(modes, c.position_rad, c.velocity_rad_s, c.current_a)
        except ValueError as exc:  # a non-finite set-point: keep the last command
            log.warning("CAN server: command %d rejected: %s", cmd.number, exc)
            self.actuator["rejected"] += 1
            return
        self._last_command = cmd
        self.actuator["applied_number"] = cmd.number
        self.actuator["applied_cycle"] = self.cycle

    def run_cycle(self) -> None:
        d = self.driver
        t_start = time.monotonic()
        self.check_estop()
        d.begin_cycle()
        self.cycle += 1
        window = self.read_window_s if self.wide_window else \
            max(0.0, d.read_deadline - d.clock())
        d.wait_samples(window)
        record = d.end_cycle()
        if self.lockstep:
            self._await_serial()
        self._publish(record)
        if self.pot_watch is not None and not d.safe and d.estop is None:
            self._watch(record.fresh)
        problems = platform_problems(self.segment, (DeviceKind.FTS, DeviceKind.IMU))
        if problems and not d.safe:
            d.enter_safe_state(DriverFault(FaultReason.DEVICE_SILENT,
                                           "watchdog: " + "; ".join(map(str, problems))))
        if d.safe:
            self._write_cycle(time.monotonic_ns())
            return
        if self.check_estop():  # latched: quick stop instead of commands, still cycling
            d.send_commands()
            d.heartbeat()
            self._write_cycle(time.monotonic_ns())
            self._count_rate()
            return
        if self.lockstep:
            _, pid, _ = self.ring.head()
            deadline = time.monotonic() + self.config.lockstep_command_timeout_s if pid \
                else None
        else:
            deadline = max(time.monotonic(), t_start + self.period_s - d.command_reserve_s
                           - self.config.command_margin_s)
        cmd = self._command_wait(deadline)
        if cmd is not None and not d.safe and d.estop is None:
            self._apply(cmd)
        self.actuator["tail"] = self.ring.tail
        if not d.safe:
            d.send_commands()
            for n in d.links:
                self.actuator["frames"][n - 1] += len(self.plan.command_cycle_frames(
                    n, d.sent_modes))
        self.segment.write("actuator", self.actuator)
        d.heartbeat()
        if d.safe or d.estop is not None:
            self._write_cycle(time.monotonic_ns())
        self._count_rate()

    def _await_serial(self) -> None:
        """Lockstep: before the cycle is published, every running serial server publishes
        twice more, so what the FTS amplifiers and the IMU had sent when the amplifiers
        answered the SYNC is in the snapshot of this cycle (a stand-in robot writes its
        serial frames of the cycle before it answers; docs/platform.md)."""
        pending = []
        for role, block in ((ServerRole.RS485, "fts"), (ServerRole.IMU, "imu")):
            st = self.segment.read("servers", role)
            if int(st["pid"]) and int(st["state"]) == int(ServerState.RUNNING):
                rec = self.segment.record(block)
                seq = rec.sequence
                pending.append((rec, (seq + 1) // 2 * 2 + 4))  # two whole writes from now
        deadline = time.monotonic() + SERIAL_CATCH_UP_S
        while pending and time.monotonic() < deadline:
            pending = [(r, want) for r, want in pending if r.sequence < want]
            if pending:
                self.driver.heartbeat()
                time.sleep(RING_POLL_S)

    def _count_rate(self) -> None:
        self._rate_n += 1
        now = time.monotonic()
        if now - self._rate_t0 >= 1.0:
            self.rate_hz = self._rate_n / (now - self._rate_t0)
            self._rate_t0, self._rate_n = now, 0

    def run(self) -> None:
        """Cycle until stopped or in the safe state (then keep reporting until stopped)."""
        next_t = time.monotonic()
        if self.lockstep:  # the controller's attaching starts the clock
            while not self._stop.is_set() and self.ring.head()[1] == 0:
                self._status("waiting for the controller (lockstep)")
                self.driver.heartbeat()
                self._stop.wait(0.01)
        last_status = 0.0
        while not self._stop.is_set():
            head, pid, _ = self.ring.head()
            if self.lockstep and pid == 0 and head == self.ring.tail and self.cycle > 0:
                # the controller detached (its close() disabled the amplifiers): the
                # virtual robot waits, as before the first attach, for the next one
                self._status("controller detached (lockstep): waiting"
                             + (", amplifiers disabled" if self.driver.disabled else ""))
                self.driver.heartbeat()
                self.check_estop()
                self._stop.wait(0.01)
                continue
            if self.driver.safe:  # power stages off; the master stays alive (heartbeat)
                self._status(f"SAFE STATE: {self.fault}")
                self.driver.heartbeat()
                self._stop.wait(self.driver.config.heartbeat_producer_ms / 1000.0 or 0.05)
                continue
            try:
                self.run_cycle()
            except AaubotError as exc:
                if not self.driver.safe:
                    self.driver.enter_safe_state(DriverFault(FaultReason.BUS_OFF, str(exc)))
                continue
            now = time.monotonic()
            if now - last_status > 0.05:
                self._status(f"cycle {self.cycle}" if self.driver.estop is None else
                             f"EMERGENCY STOP (latched, cycle {self.cycle}): "
                             f"{self.driver.estop}")
                last_status = now
            if not self.lockstep:
                next_t += self.period_s
                delay = next_t - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                elif delay < -self.period_s:  # overran by a period: do not catch up
                    next_t = time.monotonic()

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        """Disable the amplifiers (control word 0) and release the buses."""
        self.driver.close()
        self._write_cycle(time.monotonic_ns())
        self._status(f"stopped, amplifiers disabled{': ' + self.fault if self.fault else ''}",
                     ServerState.STOPPED)


def main(argv: list[str] | None = None) -> int:
    """``python -m aaubot.platform.servers.can_server --shm NAME --bus 1=pcan:... ...``"""
    from aaubot.platform.servers.canbus import open_can_bus, parse_bus_specs

    p = argparse.ArgumentParser(prog="aaubot-can-server", description=__doc__.split("\n")[0])
    p.add_argument("--shm", required=True)
    p.add_argument("--bus", action="append", default=[], metavar="N=IFACE:CHANNEL",
                   help="CAN bus N (1..5, Table K.1), e.g. 1=pcan:PCAN_USBBUS1")
    p.add_argument("--commissioning", default=None, metavar="JSON",
                   help="the amplifiers' SDO commissioning (0x60FB, 0x60F9, 0x6065) as "
                        "Commissioning JSON; default: seed Table 7.1, V2, 2000 qc")
    p.add_argument("--robot-config", default=None, metavar="TOML",
                   help="robot configuration (potentiometer calibration, homing, watch); "
                        "default: the checked-in robot.toml when --home is given")
    p.add_argument("--home", action="store_true",
                   help="home the encoders from the potentiometers before enabling, and "
                        "watch encoder against potentiometer while running")
    p.add_argument("--encoders-homed", action="store_true",
                   help="without --home: the amplifiers' position counters already hold the "
                        "joint angles (homed before, not power-cycled since)")
    p.add_argument("--command-timeout-s", type=float, default=None, metavar="S",
                   help="lockstep: how long a cycle waits for the attached controller's "
                        "command before the safe state (default 5)")
    p.add_argument("--read-window-s", type=float, default=None, metavar="S",
                   help="how long a cycle waits for its TxPDOs (default: real amplifiers' "
                        "bus time; the loopback hub needs ~0.25 s)")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="can-server: %(message)s")
    try:
        seg = Segment.attach(args.shm)
        specs = parse_bus_specs(args.bus)
        if not specs:
            raise DeviceError("no CAN bus given (--bus N=IFACE:CHANNEL)")
        buses = {n: open_can_bus(s) for n, s in specs.items()}
        from aaubot.platform.can.commissioning import Commissioning

        robot_config = None
        if args.robot_config is not None or args.home:
            from aaubot.platform.config import load_config

            robot_config = load_config(args.robot_config)
        config = CanServerConfig() if args.command_timeout_s is None else \
            CanServerConfig(lockstep_command_timeout_s=args.command_timeout_s)
        server = CanServer(seg, buses, config, commissioning=None if args.commissioning is None
                           else Commissioning.from_json(args.commissioning),
                           robot_config=robot_config, home=args.home,
                           read_window_s=args.read_window_s,
                           encoders_homed=args.encoders_homed)
        server.start()
    except AaubotError as exc:
        print(f"can-server: error: {exc}", file=sys.stderr, flush=True)
        return 2
    from aaubot.platform.servers.signals import on_stop_signals

    on_stop_signals(server.stop)
    try:
        server.run()
    finally:
        server.close()
        for b in buses.values():
            b.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
