"""The emulated robot: one virtual robot behind 23 EPOS, 6 Lorenz and 1 Xsens emulators.

The device emulators speak the wire protocols (CANopen on the five buses, Lorenz SOSM and
Xsens MTData2 on pseudo-terminals) and take their physics from one
:class:`~aaubot.sim.robot.VirtualRobot` (DESIGN.md: software in the loop).

Lockstep with the drivers (so that a platform run reproduces the in-process run): the
virtual robot does not run on a clock; it advances one control period per SYNC cycle.

* Every frame of the five buses goes through one dispatcher thread, stamped with the
  *model* time (not the wall clock), so each EPOS emulator runs exactly
  ``period / 1 ms`` regulator ticks per cycle (seed eq. 7.21: 1 ms).
* When the SYNC of cycle k (k >= 2) has arrived on every bus, the emulators run their
  first ``n - 1`` ticks of the period, which hands their demands (power stage, mode,
  set-point: what the driver's RxPDOs and control words of cycle k-1 made of them) to
  :class:`VirtualRobotMotor`; the demands become a :class:`CommandSet`, the virtual robot
  steps one period with it and is read once (one noise draw per period, as in process).
  Then the SYNC is delivered: the last tick returns the new motor sample and the TxPDOs
  carry the state at ``t_k``.  Cycle 1 reports the initial state (no step), so cycle k's
  readings are the state at ``(k - 1) * period``, as ``VirtualRobot.read`` after k - 1
  steps.
* The EPOS emulator (:mod:`aaubot.platform.can.epos_emulator`) is the protocol side: SDO,
  NMT, PDO mappings, device state machine, following-error trip; the position/velocity
  regulators and the trajectory generator's physics are the virtual robot's amplifiers
  (:mod:`aaubot.sim.amplifier`).  In the profile modes the emulator's own profile
  generator output is passed on as a POSITION / VELOCITY set-point held over the period
  (an approximation: the POSITION, VELOCITY and CURRENT modes are exact).
* The Lorenz and Xsens emulators run on the model clock (M5): when the virtual robot has
  stepped to ``t_k``, each writes exactly the frames whose sample time lies in
  ``(t_{k-1}, t_k]`` (FTS 1250 S/s: 5 per 4 ms period; IMU 200 Hz: 0.8 per period, by
  simulated time), each carrying the newest virtual-robot reading at or before its sample
  time (zero-order hold of the 250 Hz readings).  In lockstep the SYNC is answered only
  when the drivers have read those frames from their ports (bounded by
  :data:`SERIAL_WAIT_S`; the CAN server of a lockstep platform then waits for the serial
  servers' next publications), so the controller's read of cycle k sees the FTS and
  IMU values of cycle k: a platform run is reproducible frame for frame.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from dataclasses import replace

import can
import canopen
import numpy as np

from aaubot.platform.can.epos_emulator import AmplifierDemand, EposEmulator, MotorSample
from aaubot.platform.can.od import COB_SYNC, EPOS_SAMPLE_PERIOD_S
from aaubot.platform.can.units import joint_units, pot_code_of_angle
from aaubot.platform.shm.layout import (
    N_FTS_AMPLIFIERS,
    DeviceKind,
)
from aaubot.robot.joints import N_JOINTS
from aaubot.robot.wiring import MOTORS_BY_INDEX, N_MOTORS
from aaubot.robotio.interface import AmplifierMode, CommandSet, SensorSnapshot

__all__ = ["VirtualRobotMotor", "LockstepEmulation", "command_from_demands",
           "motor_samples", "build_robot", "SERIAL_WAIT_S"]

VIEW_DTYPE = np.dtype([  # what only the devices know (LockstepEmulation.view)
    ("time_s", "<f8"),  # virtual robot time
    ("steps", "<u8"),  # control periods stepped
    ("joint_position_rad", "<f8", (N_JOINTS,)),  # ground truth
    ("joint_velocity_rad_s", "<f8", (N_JOINTS,)),
    ("base_position_m", "<f8", (3,)), ("base_quat_wxyz", "<f8", (4,)), ("com_m", "<f8", (3,)),
    ("drive_enabled", "u1", (N_MOTORS,)),  # emulated EPOS power stage on
    ("node_present", "u1", (N_MOTORS,)),  # emulated EPOS on its bus
    ("fts_present", "u1", (N_FTS_AMPLIFIERS,)),
    ("imu_present", "u1"), ("_pad", "u1", (7,)),
    ("serial_frames", "<u8"),  # FTS frames + IMU packets emitted (lockstep: by model time)
    ("serial_late", "<u8"),  # lockstep cycles whose serial frames were not published in time
    ("quick_stop_sync", "<i8", (N_MOTORS,)),  # SYNCs the EPOS had seen at its first quick
    # stop (-1: none)
    ("heartbeat_disables", "<u4", (N_MOTORS,)),  # heartbeat timeouts that switched the
    # EPOS's power stage off (a timeout after an orderly stop finds it off already)
    ("drive_state", "<u2", (N_MOTORS,)),  # statusword state bits (DriveState)
    ("nmt_state", "u1", (N_MOTORS,)),  # NMT state (0x04 stopped, 0x05 op., 0x7F pre-op.)
    ("_pad2", "u1", (1,)),
], align=True)

log = logging.getLogger(__name__)
_UNITS = [joint_units(m.joint) for m in MOTORS_BY_INDEX]
SERIAL_WAIT_S = 1.0
"""Lockstep: how long a cycle waits for the serial drivers to read its frames (a loaded
machine needs a few ms; a dead driver costs this once, counted in ``serial_late``)."""
_TIME_EPS_S = 1e-9  # sample time vs snapshot time: float sums of periods
HEARTBEAT_CHECK_S = 0.005
"""How often the emulated amplifiers' heartbeat consumers look at their timers."""


class VirtualRobotMotor:
    """The :class:`~aaubot.platform.can.epos_emulator.MotorBackend` of one emulated EPOS:
    keeps the last demand for the virtual robot and returns the sample the lockstep put
    here (the motor's state at the end of the present period)."""

    def __init__(self, sample: MotorSample, read_pot=None):
        self.sample = sample
        self.demand: AmplifierDemand | None = None
        if read_pot is not None:  # power-up model: a fresh potentiometer reading per SDO
            self.read_potentiometer_code = read_pot

    def step(self, demand: AmplifierDemand) -> MotorSample:
        self.demand = demand
        return self.sample


def command_from_demands(demands: list[AmplifierDemand | None]) -> CommandSet:
    """The virtual robot's command set from the 23 emulated amplifiers' demands (motor
    index order): EPOS units back to joint side through Table 5.2's gears (C5 signs)."""
    mode = np.full(N_MOTORS, int(AmplifierMode.DISABLED))
    pos = np.zeros(N_MOTORS)
    vel = np.zeros(N_MOTORS)
    cur = np.zeros(N_MOTORS)
    for k, d in enumerate(demands):
        if d is None or not d.enabled:
            continue
        u = _UNITS[k]
        if d.mode in (AmplifierMode.POSITION, AmplifierMode.PROFILE_POSITION):
            mode[k] = int(AmplifierMode.POSITION)
            pos[k] = u.position_rad(d.position_qc)
        elif d.mode in (AmplifierMode.VELOCITY, AmplifierMode.PROFILE_VELOCITY):
            mode[k] = int(AmplifierMode.VELOCITY)
            vel[k] = u.velocity_rad_s(d.velocity_rpm)
        elif d.mode is AmplifierMode.CURRENT:
            mode[k] = int(AmplifierMode.CURRENT)
            cur[k] = u.current_a(d.current_ma)
    return CommandSet(mode, pos, vel, cur)


def motor_samples(snap: SensorSnapshot) -> list[MotorSample]:
    """What each amplifier measures, from one virtual-robot snapshot: encoder (qc, as
    homed at joint zero), velocity (rpm), current (mA), potentiometer (10-bit code)."""
    out = []
    for k, m in enumerate(MOTORS_BY_INDEX):
        j = m.joint.index
        u = _UNITS[k]
        q = snap.joint_position_rad[j]
        v = snap.joint_velocity_rad_s[j]
        a = snap.joint_absolute_rad[j]
        i = snap.motor_current_a[k]
        out.append(MotorSample(
            position_qc=u.position_qc(q) if math.isfinite(q) else 0,
            velocity_rpm=u.velocity_rpm(v) if math.isfinite(v) else 0,
            current_ma=u.current_ma(i) if math.isfinite(i) else 0,
            potentiometer_code=pot_code_of_angle(a) if math.isfinite(a) else 512))
    return out


class _Tagger(can.Listener):
    def __init__(self, bus: int, q: queue.Queue):
        self.bus = bus
        self.q = q

    def on_message_received(self, msg: can.Message) -> None:
        self.q.put((self.bus, msg))


class LockstepEmulation:
    """The emulated devices of the whole robot around one virtual robot.

    ``buses``: bus number -> python-can bus (the emulator's side); ``serial``: also start
    the six Lorenz and the Xsens emulators on ptys (their paths in :attr:`fts_paths`,
    :attr:`imu_path`)."""

    def __init__(self, buses: dict[int, can.BusABC], robot, serial: bool = True,
                 serial_lockstep: bool = True, powerup=None):
        """``powerup``: a :class:`~aaubot.platform.servers.powerup.PowerUpModel` (the
        stand-in robot of ``platform emulate``): encoders count from 0 at the initial pose,
        potentiometers with its offsets, gain errors, noise and drift; None: ideal homing
        (encoders from joint zero, the virtual robot's own potentiometers)."""
        self.robot = robot
        self.powerup = powerup
        self.period_s = robot.control_period_s
        self.snapshot = robot.read()  # t = 0: the reading of cycle 1
        # the virtual robot's readings by model time (the serial emulators' sources)
        self._history: list[tuple[float, SensorSnapshot]] = [(0.0, self.snapshot)]
        self.serial_lockstep = serial_lockstep
        self.serial_frames = 0
        self.serial_late = 0
        self.encoder_origin_qc = np.zeros(N_MOTORS, dtype=np.int64)
        if powerup is not None:  # the counters start at 0 where the joints stand
            q0 = robot.ground_truth().joint_position_rad
            self.encoder_origin_qc[:] = [_UNITS[k].position_qc(q0[m.joint.index])
                                         for k, m in enumerate(MOTORS_BY_INDEX)]
        samples = self._samples(self.snapshot)
        self.backends = [VirtualRobotMotor(s, None if powerup is None else
                                           (lambda j=m.joint.index: self._read_pot(j)))
                         for s, m in zip(samples, MOTORS_BY_INDEX, strict=True)]
        self.emulators: dict[int, EposEmulator] = {}  # motor index -> emulator
        self.networks: dict[int, canopen.Network] = {}
        self.buses = buses
        self.model_time_s = 0.0
        self.syncs = 0
        self.steps = 0
        self._queue: queue.Queue = queue.Queue()
        self._pending_sync: dict[int, can.Message] = {}
        for number, bus in sorted(buses.items()):
            net = canopen.Network(bus)
            self.networks[number] = net
            for m in MOTORS_BY_INDEX:
                if m.can_bus == number:
                    emu = EposEmulator(m.node_id, self.backends[m.index])
                    emu.attach(net)
                    # one tick at t = 0 loads the initial sample (position actual for the
                    # driver's start-up SDO reads); the clock origin half a tick off the
                    # 1 ms grid keeps int() in the tick count away from rounding edges
                    emu.advance_to(-1.5 * EPOS_SAMPLE_PERIOD_S)
                    emu.advance_to(0.0)
                    self.emulators[m.index] = emu
        self._notifiers = []
        for n, bus in buses.items():
            if callable(getattr(bus, "add_listener", None)):  # simulated bus of the CAN hub
                bus.add_listener(lambda msg, n=n: self._queue.put((n, msg)))
            else:  # python-can virtual
                self._notifiers.append(can.Notifier(bus, [_Tagger(n, self._queue)], 0.05))
        self.fts_emulators: list = []
        self.imu_emulator = None
        if serial:
            self._start_serial()
        self._stop = threading.Event()
        self._requests: queue.Queue = queue.Queue()
        self.fault_log: list[str] = []
        self._commissioned: list[tuple | None] = [None] * N_MOTORS

    # ---- power-up imperfections (platform emulate) --------------------------------------
    def _true_q(self) -> np.ndarray:
        """The virtual robot's true joint angles (its qpos; ground_truth() costs ~20 ms)."""
        return self.robot.data.qpos[self.robot.index.qpos]

    def _read_pot(self, joint_index: int) -> int:
        q = self._true_q()[joint_index]
        return self.powerup.code(joint_index, q, self.model_time_s)

    def _samples(self, snap: SensorSnapshot) -> list[MotorSample]:
        samples = motor_samples(snap)
        if self.powerup is None:
            return samples
        q = self._true_q()
        t = getattr(self, "model_time_s", 0.0)
        return [replace(s, position_qc=s.position_qc - int(self.encoder_origin_qc[k]),
                        potentiometer_code=self.powerup.code(m.joint.index,
                                                             q[m.joint.index], t))
                for k, (s, m) in enumerate(zip(samples, MOTORS_BY_INDEX, strict=True))]

    def _demands_to_robot(self, demands: list) -> list:
        if self.powerup is None:
            return demands
        return [d if d is None else replace(d, position_qc=d.position_qc
                                            + float(self.encoder_origin_qc[k]))
                for k, d in enumerate(demands)]

    # ---- serial devices ----------------------------------------------------------------
    def _start_serial(self) -> None:
        from aaubot.platform.calibration import ThreeBeamSensor
        from aaubot.platform.serial.fts_layout import AMPLIFIERS, Foot
        from aaubot.platform.serial.lorenz_emulator import LorenzAmplifierEmulator
        from aaubot.platform.serial.sources import FootBridgeSignals
        from aaubot.platform.serial.xsens_emulator import XsensEmulator

        calibration = ThreeBeamSensor().calibration()
        signals = {side: FootBridgeSignals(
            lambda t, s=side: getattr(self.snapshot_at(t), f"fts_{s}").as_array(), calibration)
            for side in ("right", "left")}
        clock = self._model_time
        for spec in AMPLIFIERS:  # seed Table 4.1 order
            side = "right" if spec.foot is Foot.RIGHT else "left"
            emu = LorenzAmplifierEmulator(spec.sw_id, spec.hw_id,
                                          signals[side].for_beam(spec.beam),
                                          noise_counts_rms=0.0,  # noise: the robot's own
                                          clock=clock)
            self.fts_emulators.append(emu.start())
        self.imu_emulator = XsensEmulator(lambda t: self.snapshot_at(t).imu,
                                          clock=clock).start()

    def _model_time(self) -> float:
        return self.model_time_s

    def snapshot_at(self, t_s: float) -> SensorSnapshot:
        """The newest virtual-robot reading taken at or before model time ``t_s``."""
        for t, snap in reversed(self._history):
            if t <= t_s + _TIME_EPS_S:
                return snap
        return self._history[0][1]

    def _emit_serial(self) -> None:
        """Write the serial frames due at the model time; with ``serial_lockstep`` wait until
        the drivers have read them (each port's unread bytes 0) before the SYNC is
        answered, on every port whose driver read the last cycle's frames (a driver that
        keeps up: before a driver opens a port, its frames wait in the pty unread)."""
        t = self.model_time_s
        emus = [*self.fts_emulators, *([] if self.imu_emulator is None else
                                       [self.imu_emulator])]
        readers = [e for e in emus if e.unread_bytes() == 0] if self.serial_lockstep else []
        for emu in emus:
            self.serial_frames += emu.emit_until(t)
        if readers:
            self._await_read(readers)

    def _await_read(self, emus: list) -> None:
        deadline = time.monotonic() + SERIAL_WAIT_S
        while True:
            pending = [e for e in emus if e.present and e.unread_bytes() > 0]
            if not pending:
                return
            if time.monotonic() > deadline:
                self.serial_late += 1
                log.warning("emulation: serial frames of t = %.3f s not read within %g s "
                            "(%d ports)", self.model_time_s, SERIAL_WAIT_S, len(pending))
                return
            time.sleep(50e-6)

    @property
    def fts_paths(self) -> list[str]:
        return [e.port_path for e in self.fts_emulators]

    @property
    def imu_path(self) -> str | None:
        return None if self.imu_emulator is None else self.imu_emulator.port_path

    # ---- the lockstep ------------------------------------------------------------------
    def _cycle(self) -> None:
        self.syncs += 1
        if self.syncs > 1:
            t_next = (self.steps + 1) * self.period_s  # model time, no accumulated sum
            pre = t_next - EPOS_SAMPLE_PERIOD_S  # all ticks but the last
            for emu in self.emulators.values():
                if emu.network is not None:
                    emu.advance_to(pre)
            demands = [b.demand if self.emulators[k].network is not None else None
                       for k, b in enumerate(self.backends)]
            self._apply_commissioning(demands)
            self.robot.write(command_from_demands(self._demands_to_robot(demands)))
            self.robot.step()
            self.steps += 1
            self.snapshot = self.robot.read()
            self.model_time_s = t_next
            for backend, sample in zip(self.backends, self._samples(self.snapshot),
                                       strict=True):
                backend.sample = sample
            self._history = [*self._history[-2:], (t_next, self.snapshot)]
            self.model_time_s = t_next
        self._emit_serial()
        for number, msg in sorted(self._pending_sync.items()):
            self.networks[number].notify(COB_SYNC, msg.data, self.model_time_s)
        self._pending_sync.clear()

    def _apply_commissioning(self, demands: list[AmplifierDemand | None]) -> None:
        """The regulator parameters each EPOS was commissioned with by SDO (0x60FB, 0x60F9)
        become those of the virtual robot's amplifier behind it: the emulated loops run
        what the driver wrote, as real amplifiers would (equal to the in-process robot's
        when the driver commissions the walk's values)."""
        amps = getattr(self.robot, "amplifiers", None)
        if amps is None:
            return
        from aaubot.platform.can.commissioning import position_gains_si, velocity_gains_si

        for k, d in enumerate(demands):
            if d is None:
                continue
            key = (d.gains, d.velocity_gains)
            if self._commissioned[k] == key:
                continue
            amp = amps[k]
            base = amp.config.position_gains
            amp.set_position_gains(position_gains_si(base, d.gains))
            # the amplifier reads its velocity PI from its config every tick
            amp.config = replace(amp.config, velocity_gains=velocity_gains_si(d.velocity_gains),
                                 position_gains=position_gains_si(base, d.gains))
            self._commissioned[k] = key

    def poll(self, timeout_s: float = 0.05) -> bool:
        """Deliver one received frame (False on timeout)."""
        try:
            number, msg = self._queue.get(timeout=timeout_s)
        except queue.Empty:
            return False
        if msg.is_error_frame or msg.is_remote_frame:
            return True
        if msg.arbitration_id == COB_SYNC:
            self._pending_sync[number] = msg
            if len(self._pending_sync) == len(self.networks):
                self._cycle()
            return True
        self.networks[number].notify(msg.arbitration_id, msg.data, self.model_time_s)
        return True

    def check_heartbeats(self) -> bool:
        """The amplifiers' heartbeat consumers (their own clock: ``time.monotonic``), when
        every frame received so far has been delivered (a busy emulation is no silent
        master).  True if one tripped."""
        if not self._queue.empty():
            return False
        tripped = False
        for emu in self.emulators.values():
            if emu.network is not None:
                tripped |= emu.check_heartbeat()
        return tripped

    def run(self) -> None:
        last_check = 0.0
        while not self._stop.is_set():
            self.poll(HEARTBEAT_CHECK_S)
            now = time.monotonic()
            if now - last_check >= HEARTBEAT_CHECK_S:
                last_check = now
                self.check_heartbeats()
            self._serve_control()

    def stop(self) -> None:
        self._stop.set()

    # ---- faults on request (tests, `platform up --unplug`) -----------------------------
    def unplug(self, kind: DeviceKind, index: int) -> None:
        """Pull a device's cable: an EPOS leaves its bus, an FTS/IMU pty closes."""
        if kind is DeviceKind.EPOS:
            self.emulators[index].detach()
            what = f"EPOS node {MOTORS_BY_INDEX[index].node_id:#04x}"
        elif kind is DeviceKind.FTS:
            self.fts_emulators[index].close()
            what = f"FTS amplifier {index}"
        else:
            self.imu_emulator.close()
            what = "IMU"
        self.fault_log.append(f"unplugged {what}")
        log.warning("emulation: unplugged %s", what)

    def request(self, fn) -> None:
        """Run ``fn(self)`` in the emulation's own thread, between two frames (the stand-in's
        control channel: unplug, view)."""
        self._requests.put(fn)

    def _serve_control(self) -> None:
        while not self._requests.empty():
            self._requests.get_nowait()(self)

    # ---- state for the supervisor and the tests -----------------------------------------
    def view(self) -> dict:
        """The emulator's view (what only the devices know: ground truth, power stages,
        quick stops, heartbeat timeouts), the fields of the ``emulation`` record as JSON
        types."""
        rec = self._record()
        return {name: (rec[name].tolist() if rec[name].shape else rec[name].item())
                for name in VIEW_DTYPE.names if not name.startswith("_")}

    def _record(self) -> np.void:
        gt = self.robot.ground_truth()
        rec = np.zeros(1, VIEW_DTYPE)[0]
        rec["time_s"] = gt.time_s
        rec["steps"] = self.steps
        rec["joint_position_rad"] = gt.joint_position_rad
        rec["joint_velocity_rad_s"] = gt.joint_velocity_rad_s
        rec["base_position_m"] = gt.base_position_m
        rec["base_quat_wxyz"] = gt.base_quat_wxyz
        rec["com_m"] = gt.com_m
        rec["quick_stop_sync"][:] = -1
        for k, emu in self.emulators.items():
            rec["drive_enabled"][k] = emu.enabled
            rec["node_present"][k] = emu.network is not None
            qs = emu.stats.quick_stop_sync
            rec["quick_stop_sync"][k] = -1 if qs is None else qs
            rec["heartbeat_disables"][k] = emu.stats.heartbeat_disables
            rec["drive_state"][k] = int(emu.state)
            rec["nmt_state"][k] = _NMT_CODES.get(emu.nmt_state, 0)
        for k, emu in enumerate(self.fts_emulators[:N_FTS_AMPLIFIERS]):
            rec["fts_present"][k] = emu.present
        rec["imu_present"] = self.imu_emulator is not None and self.imu_emulator.present
        rec["serial_frames"] = self.serial_frames
        rec["serial_late"] = self.serial_late
        return rec

    def close(self) -> None:
        self.stop()
        for n in self._notifiers:
            n.stop(0.5)
        for emu in self.emulators.values():
            if emu.network is not None:
                emu.detach()
        for e in self.fts_emulators:
            e.close()
        if self.imu_emulator is not None:
            self.imu_emulator.close()


_NMT_CODES = {"INITIALISING": 0x00, "STOPPED": 0x04, "OPERATIONAL": 0x05,
              "PRE-OPERATIONAL": 0x7F}


def build_robot(seed: int, period_s: float, q0_deg: list[float] | None,
                spec_path: str | None = None):
    """The virtual robot: the run's :class:`~aaubot.platform.servers.simspec.SimSpec` (from
    ``spec_path``: the walk's SimConfig, description and floor friction) or the default
    robot with ``seed``; its control period must be the segment's."""
    from aaubot.errors import ConfigError
    from aaubot.platform.servers.simspec import SimSpec
    from aaubot.sim.robot import SimConfig

    q0 = None if q0_deg is None else np.radians(np.asarray(q0_deg, dtype=float))
    if spec_path is None:
        spec = SimSpec(SimConfig(control_period_s=period_s, seed=seed))
    else:
        with open(spec_path, encoding="utf-8") as fh:
            spec = SimSpec.from_json(fh.read())
    if abs(spec.config.control_period_s - period_s) > 1e-12:
        raise ConfigError(f"simulator period {spec.config.control_period_s} s differs from "
                          f"the platform's {period_s} s")
    return spec.build_robot(q0)
