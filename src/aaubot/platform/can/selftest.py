"""The emulated CAN side of the platform and the seed's CAN throughput test (App. I).

:class:`EmulatedCanPlatform` wires 23 emulated EPOS amplifiers (Table K.1) onto five
simulated buses (:mod:`~aaubot.platform.can.simbus`, in-process, each frame on the wire
for its exact bit time) and connects the real driver (:mod:`~aaubot.platform.can.epos_driver`)
to them.  The driver configures the amplifiers by SDO exactly as on the robot.

:func:`run_throughput_test` is App. I redone: every amplifier in position mode, a ramp on
the left arm (joint 19) and the rest held, for a number of cycles at a given rate.  A
sample is lost when an amplifier's TxPDOs of a cycle did not arrive between that cycle's
SYNC and the read deadline; the seed's own check (equal consecutive relative angles of the
left arm, App. I.1) is reported beside it.  In real time the loop period and its jitter
are measured on the host's monotonic clock.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from aaubot.errors import ConfigError, DeviceError
from aaubot.platform.can.epos_driver import DriverConfig, EposDriver
from aaubot.platform.can.epos_emulator import (
    EmulatedBusNodes,
    EposEmulator,
    MotorBackend,
    SimpleMotorBackend,
    node_transmitter,
)
from aaubot.platform.can.plan import BUSES, PdoPlan
from aaubot.platform.can.simbus import SimCanEndpoint, SimulatedCanSystem
from aaubot.robot.joints import Joint
from aaubot.robot.wiring import MOTORS_BY_INDEX, MotorSlot

BackendFactory = Callable[[MotorSlot], MotorBackend]


def simple_backends(slot: MotorSlot) -> MotorBackend:
    return SimpleMotorBackend(slot.joint)


class EmulatedCanPlatform:
    """Five simulated buses, 23 emulated amplifiers and the driver, in one process."""

    def __init__(self, plan: PdoPlan, rate_hz: float, realtime: bool = True,
                 buses: tuple[int, ...] = BUSES, backend_factory: BackendFactory = simple_backends,
                 trace: bool = False, sync_response_delay_s: float = 0.0,
                 driver_config: DriverConfig | None = None):
        self.plan = plan
        self.system = SimulatedCanSystem(buses, realtime=realtime, trace=trace)
        self.emulators: dict[int, EposEmulator] = {}
        self.groups: dict[int, EmulatedBusNodes] = {}
        self.host_endpoints: dict[int, SimCanEndpoint] = {}
        for b in buses:
            sim = self.system.buses[b]
            emu_ep = SimCanEndpoint(sim, "epos", fifo=False, transmitter_of=node_transmitter,
                                    queue_messages=False)
            emus = [EposEmulator(m.node_id, backend_factory(m), sync_response_delay_s)
                    for m in plan.motors_on_bus(b)]
            self.emulators.update({e.node_id: e for e in emus})
            self.groups[b] = EmulatedBusNodes(emu_ep, emus)
            self.host_endpoints[b] = SimCanEndpoint(sim, "host", fifo=True,
                                                    queue_messages=False)
        cfg = driver_config or DriverConfig(plan=plan, rate_hz=rate_hz)
        self.driver = EposDriver(dict(self.host_endpoints), cfg)

    @property
    def scheduler(self):
        return self.system.scheduler

    def bring_up(self) -> None:
        """Configure by SDO and enable (the scheduler thread runs meanwhile; a simulated
        scheduler free-runs and is stopped again afterwards)."""
        self.system.start()
        try:
            self.driver.configure()
            self.driver.start()
        finally:
            if not self.scheduler.realtime:
                self.scheduler.wait_idle(2.0)
                self.system.stop()

    def unplug(self, node_id: int) -> None:
        """Pull one amplifier's cable mid-run."""
        bus = next(m.can_bus for m in MOTORS_BY_INDEX if m.node_id == node_id)
        self.groups[bus].unplug(node_id)

    def close(self) -> None:
        try:
            self.driver.close()
            if not self.scheduler.realtime and not self.scheduler.running:
                self.scheduler.run_until(self.scheduler.now + 0.01)
        finally:
            self.system.stop()
            for g in self.groups.values():
                g.close()
            for ep in self.host_endpoints.values():
                ep.shutdown()
            for g in self.groups.values():
                g.bus.shutdown()


class HubCanPlatform:
    """The multi-process arrangement: a hub process (:mod:`~aaubot.platform.can.hub`)
    holds the five bit-timed buses and the 23 emulated amplifiers; the driver runs in
    this process and reaches them over 127.0.0.1 TCP (like the seed's USB-CAN adapters)."""

    scheduler = None
    system = None

    def __init__(self, plan: PdoPlan, rate_hz: float,
                 driver_config: DriverConfig | None = None):
        from aaubot.platform.can.hub import HubCanBus

        self.plan = plan
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "aaubot.platform.can.hub", "--emulate", "--plan",
             plan.name if plan.name in ("seed", "all", "position_velocity") else "seed"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline() if self.proc.stdout else ""
        if not line.startswith("port "):
            self.proc.kill()
            raise DeviceError(f"the CAN hub did not start (said {line!r})")
        port, token = int(line.split()[1]), line.split()[3]
        self.buses = {b: HubCanBus(f"{port}/{b}", name="host", queue_messages=False,
                                   token=token) for b in BUSES}
        cfg = driver_config or DriverConfig(plan=plan, rate_hz=rate_hz)
        self.driver = EposDriver(dict(self.buses), cfg)
        self.emulators: dict = {}

    def bring_up(self) -> None:
        self.driver.configure()
        self.driver.start()

    def latency_p99_ms(self) -> float | None:
        lat = [x for b in self.buses.values() for x in b.latency_samples_s]
        return float(np.percentile(lat, 99) * 1e3) if lat else None

    def close(self) -> None:
        try:
            self.driver.close()
        finally:
            for b in self.buses.values():
                b.shutdown()
            if self.proc.stdin:
                self.proc.stdin.close()  # the hub stops when its stdin closes
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()  # the hub process we started


@dataclass
class ThroughputResult:
    """Outcome of the App. I test."""

    rate_hz: float
    cycles: int
    samples: int
    lost_samples: int
    left_arm_repeated: int
    loop_periods_s: list[float] = field(default_factory=list)
    emulation_lag_s: list[float] = field(default_factory=list)
    overruns: int = 0
    realtime: bool = True
    bus_utilisation: dict[int, float] = field(default_factory=dict)

    @property
    def lost_samples_fraction(self) -> float:
        return self.lost_samples / self.samples if self.samples else 0.0

    def period_p99_ms(self) -> float | None:
        if not self.realtime or not self.loop_periods_s:
            return None
        return float(np.percentile(np.asarray(self.loop_periods_s), 99) * 1e3)

    def jitter_p99_ms(self) -> float | None:
        if not self.realtime or not self.loop_periods_s:
            return None
        jitter = np.abs(np.asarray(self.loop_periods_s) - 1.0 / self.rate_hz)
        return float(np.percentile(jitter, 99) * 1e3)


LEFT_ARM = Joint.LEFT_SHOULDER_PITCH
WARMUP_CYCLES = 10
"""Cycles at the start not checked for repeated left-arm values (the motor is still
accelerating into the ramp; the seed checked only the last 1000 samples, App. I.1)."""
RAMP_RATE_RAD_S = 0.1
RAMP_LOW_RAD = -0.5  # inside Table 5.3's -33..+6 deg of the arm


def left_arm_ramp(t_s: float) -> float:
    """Triangle ramp 0 -> -0.5 rad -> 0 at 0.1 rad/s (the App. I input, kept in limits)."""
    span = -RAMP_LOW_RAD
    period = 2 * span / RAMP_RATE_RAD_S
    phase = (t_s % period) * RAMP_RATE_RAD_S
    return -(phase if phase <= span else 2 * span - phase)


def run_throughput_test(platform: EmulatedCanPlatform, cycles: int,
                        command: Callable[[float], np.ndarray] | None = None) -> ThroughputResult:
    """Run ``cycles`` driver cycles (App. I).  ``command(t)`` gives the 19 joint set-points
    (default: the left-arm ramp, everything else at its start position)."""
    drv = platform.driver
    sched = platform.scheduler
    rate = drv.config.rate_hz
    period = 1.0 / rate
    start = drv.joint_readings()["joint_position_rad"]
    hold = np.where(np.isfinite(start), start, 0.0)

    def default_command(t: float) -> np.ndarray:
        q = hold.copy()
        q[LEFT_ARM.index] = hold[LEFT_ARM.index] + left_arm_ramp(t)
        return q

    command = command or default_command
    left_motor = next(m for m in MOTORS_BY_INDEX if m.joint == LEFT_ARM)
    previous_qc: int | None = None
    repeated = 0
    lost = 0
    samples = 0
    sync_times: list[float] = []
    overruns = 0
    realtime = sched is None or sched.realtime
    if sched is None:
        pass  # another process holds the buses
    elif realtime:
        sched.lag_samples_s.clear()
    else:
        sched.run_until(sched.now)
    busy0 = {} if platform.system is None else \
        {b: (bus.stats.busy_s, sched.now) for b, bus in platform.system.buses.items()}
    t0 = drv.clock() + (0.02 if realtime else 0.0)
    k_slot = 0
    for _ in range(cycles):
        if drv.safe:
            break
        t_k = t0 + k_slot * period
        if realtime:
            wait = t_k - time.monotonic()
            if wait > 0:
                time.sleep(wait)
        else:
            sched.run_until(t_k)
        t_sync = drv.begin_cycle()
        sync_times.append(time.monotonic() if realtime else t_sync)
        if realtime:
            if not drv.wait_samples(max(0.0, drv.read_deadline - drv.clock())) and \
                    sched is not None:  # in-process: let the emulation catch up
                _catch_up(sched, drv)
        else:
            sched.run_until(drv.read_deadline, stop=drv._complete.is_set)
        record = drv.end_cycle()
        n_active = int(np.count_nonzero(drv._active))
        samples += n_active
        lost += n_active - int(np.count_nonzero(record.fresh & drv._active))
        qc = int(drv.position_qc[left_motor.index])
        if previous_qc is not None and qc == previous_qc and len(sync_times) > WARMUP_CYCLES:
            repeated += 1
        previous_qc = qc
        # The ramp advances per cycle run (Simulink time k * T, seed 4.2), so a host stall
        # that skips cycle slots never turns into a set-point jump.
        q = command(len(sync_times) * period)
        motor_q = np.array([q[m.joint.index] for m in MOTORS_BY_INDEX])
        z = np.zeros(len(MOTORS_BY_INDEX))  # velocity / current motors: 0 rad/s, 0 A
        drv.set_command(drv.plan.modes, motor_q, z, z)
        drv.send_commands()
        k_slot += 1
        if realtime:
            late = int((time.monotonic() - (t0 + k_slot * period)) // period)
            if late > 0:  # the host missed whole cycle slots: skip them, count the overrun
                overruns += late
                k_slot += late
    if not realtime:
        sched.run_until(sched.now + period)
    periods = list(np.diff(sync_times)) if len(sync_times) > 1 else []
    util = {}
    if platform.system is not None:
        for b, bus in platform.system.buses.items():
            busy, t_start = busy0[b]
            util[b] = (bus.stats.busy_s - busy) / max(sched.time() - t_start, 1e-12)
    lag = list(sched.lag_samples_s) if sched is not None and realtime else []
    return ThroughputResult(rate, len(sync_times), samples, lost, repeated, periods, lag,
                            overruns, realtime, util)


def _catch_up(sched, drv: EposDriver, timeout_s: float = 30.0) -> None:
    """In-process real time: wait until the emulation has run up to the read deadline.
    The master stays alive meanwhile: its heartbeat goes on every producer period (as in
    :meth:`EposDriver.wait_samples`), so a lagging emulation never sees a master that
    merely waited for it fall silent."""
    slice_s = max(drv.config.heartbeat_producer_ms / 1000.0, 0.005)
    give_up = time.monotonic() + timeout_s
    while not sched.wait_processed(drv.read_deadline, timeout_s=slice_s):
        if time.monotonic() > give_up:
            return
        drv.heartbeat()


class BusyCore:
    """A CPU-bound child process for the duration of a measurement (the seed's loop ran
    beside other work; the issue asks for the loop's period "with the other core busy")."""

    def __init__(self, enabled: bool):
        self.proc: subprocess.Popen | None = None
        if enabled:
            self.proc = subprocess.Popen([sys.executable, "-c", "while True: pass"],
                                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def __enter__(self) -> BusyCore:
        return self

    def __exit__(self, *exc) -> None:
        if self.proc is not None:
            self.proc.kill()  # only the child we started
            self.proc.wait(timeout=5)


GIL_SWITCH_INTERVAL_S = 0.0005
"""In-process real time: the emulation thread and the driver's loop share one interpreter;
with Python's default 5 ms switch interval a busy emulation keeps the loop waiting for the
interpreter up to 5 ms after its timer fired - longer than a 2 ms cycle.  The run uses
0.5 ms (and restores the previous value)."""


SELFTEST_EXTENSIONS: dict[str, Callable[[float, float], dict]] = {}
"""Hook for the serial devices (FTS amplifiers, IMU): ``name -> fn(seconds, rate_hz)``
returning e.g. ``{"fts_amplifiers": 6}`` or ``{"imu": True}``; merged into the selftest
report.  Registered by the serial-devices code; empty until then."""


def register_selftest_extension(name: str, fn: Callable[[float, float], dict]) -> None:
    SELFTEST_EXTENSIONS[name] = fn


def selftest(seconds: float, rate_hz: float, plan: PdoPlan, realtime: bool = True,
             busy_core: bool = False, sync_response_delay_s: float = 0.0,
             transport: str = "inprocess", watchdog_cycles: int = 5) -> dict:
    """``aaubot platform selftest --emulate``: the App. I test on the emulated platform.

    ``transport``: ``inprocess`` (buses, emulators and driver in this process; exact bus
    timing, emulation lag never counted) or ``hub`` (buses and emulators in a hub process,
    the driver here over TCP: host-side latency counts, as the seed's did).
    ``watchdog_cycles`` = 0 lets an overfull plan run to the end instead of tripping the
    driver's silent-node watchdog (the seed had none)."""
    cycles = max(1, int(round(seconds * rate_hz)))
    config = DriverConfig(plan=plan, rate_hz=rate_hz, watchdog_cycles=watchdog_cycles)
    if transport == "hub":
        if not realtime:
            raise ConfigError("the hub transport runs in real time only")
        platform = HubCanPlatform(plan, rate_hz, driver_config=config)
    elif transport == "inprocess":
        platform = EmulatedCanPlatform(plan, rate_hz, realtime=realtime,
                                       sync_response_delay_s=sync_response_delay_s,
                                       driver_config=config)
    else:
        raise ConfigError(f"transport must be inprocess or hub, got {transport!r}")
    try:
        t_up = time.monotonic()
        platform.bring_up()
        bring_up_s = time.monotonic() - t_up
        amplifiers = sum(1 for e in platform.emulators.values() if e.enabled) \
            if transport == "inprocess" else int(np.count_nonzero(platform.driver._active))
        previous_switch = sys.getswitchinterval()
        if realtime and transport == "inprocess":
            sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
        try:
            with BusyCore(busy_core):
                result = run_throughput_test(platform, cycles)
        finally:
            sys.setswitchinterval(previous_switch)
        drv = platform.driver
        faults = [f.to_json() for f in drv.faults]
        ipc_latency = platform.latency_p99_ms() if transport == "hub" else None
    finally:
        platform.close()
    budget = {b.bus: b for b in plan.budget(rate_hz)}
    lag = result.emulation_lag_s
    report = {
        "can_buses": len(BUSES),
        "amplifiers": amplifiers,
        "fts_amplifiers": 0,
        "imu": False,
        "samples": result.samples,
        "lost_samples": result.lost_samples,
        "lost_samples_fraction": result.lost_samples_fraction,
        "left_arm_repeated_fraction": (result.left_arm_repeated / result.cycles
                                       if result.cycles else 0.0),
        "loop_period_p99_ms": result.period_p99_ms(),
        "loop_jitter_p99_ms": result.jitter_p99_ms(),
        "rate_hz": rate_hz,
        "cycles": result.cycles,
        "overrun_cycles": result.overruns,
        "realtime": realtime,
        "watchdog_cycles": watchdog_cycles,
        "other_core_busy": busy_core,
        "plan": plan.describe(),
        "bus_occupancy_worst_fraction": {str(b): round(budget[b].occupancy_fraction, 4)
                                         for b in budget},
        "bus_utilisation_measured": {str(b): round(u, 4)
                                     for b, u in result.bus_utilisation.items()},
        "emulation_lag_p99_ms": float(np.percentile(lag, 99) * 1e3) if lag else None,
        "bring_up_s": round(bring_up_s, 3),
        "faults": faults,
        "unknown_cob_ids": {f"0x{k:03X}": v for k, v in drv.unknown_cob_ids.items()},
        "transport": "in-process simulated buses (bit-timed)" if transport == "inprocess"
        else "hub process on 127.0.0.1 TCP (bit-timed buses + emulators), driver here",
        "delivery_latency_p99_ms": ipc_latency,
        "notes": ["fts_amplifiers and imu: the serial devices' streams over pseudo-terminals "
                  "for the same seconds, in real time (aaubot.platform.serial.selftest_ext)",
                  "a sample is lost when an amplifier's TxPDOs of a cycle are not in "
                  "between that cycle's SYNC and the read deadline"],
    }
    for fn in SELFTEST_EXTENSIONS.values():
        report.update(fn(seconds, rate_hz))
    return report


def cpu_count() -> int:
    return os.cpu_count() or 1


__all__ = ["BusyCore", "EmulatedCanPlatform", "SELFTEST_EXTENSIONS", "ThroughputResult",
           "left_arm_ramp", "register_selftest_extension", "run_throughput_test", "selftest"]
