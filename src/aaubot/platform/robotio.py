"""The platform behind the robot-I/O interface: :class:`ShmRobotIO` over the shared memory.

The controllers run unchanged on it (DESIGN.md: "the same control loop runs the
simulation and the hardware"): :meth:`ShmRobotIO.read` builds a
:class:`~aaubot.robotio.interface.SensorSnapshot` from the sensor servers' records,
:meth:`ShmRobotIO.write` puts the command set into the actuator server's ring buffer,
:meth:`ShmRobotIO.step` waits for the next cycle of the drivers.

The loop ``read -> write -> step`` has the virtual robot's timing: the snapshot of
cycle k is the state at ``t_k``; the command written after reading it is sent on the
buses in cycle k and acts from then until ``t_{k+1}``.  In lockstep emulation the
CAN server waits for that command before it starts the next cycle, so the run is
reproducible and has the in-process run's timing exactly (docs/platform.md).

Entry point for ``--backend platform``: :func:`open_platform`.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

import numpy as np

from aaubot.errors import ConfigError, DeviceError
from aaubot.platform.shm.layout import (
    SAFE_STATE_REASONS,
    Measurement,
    Segment,
    ServerRole,
    ServerState,
)
from aaubot.platform.shm.ring import CommandRingWriter, poll_interval_s
from aaubot.robot.joints import N_JOINTS
from aaubot.robot.wiring import MOTORS_BY_INDEX, N_MOTORS
from aaubot.robotio.interface import (
    AmplifierMode,
    CommandSet,
    ImuSample,
    RobotIO,
    SensorSnapshot,
    Wrench,
)

__all__ = ["ShmRobotIO", "attach_platform", "open_platform", "snapshot_from_records",
           "FIRST_MOTOR_OF_JOINT", "PlatformConfig"]

FIRST_MOTOR_OF_JOINT = np.full(N_JOINTS, -1)
"""Motor index whose encoder/potentiometer gives each joint's reading (unit 1, Table K.1);
-1 for the passive toes."""
for _m in MOTORS_BY_INDEX:
    if _m.unit == 1:
        FIRST_MOTOR_OF_JOINT[_m.joint.index] = _m.index
_JOINT_HAS_MOTOR = FIRST_MOTOR_OF_JOINT >= 0
_ENCODER_POTENTIOMETER = SAFE_STATE_REASONS.index("encoder_potentiometer")
_NAN3 = np.full(3, math.nan)


def snapshot_from_records(flags: np.void, cycle: np.void, epos: np.void, fts: np.void,
                          imu: np.void) -> SensorSnapshot:
    """A :class:`SensorSnapshot` from consistent copies of the sensor blocks.

    ``valid``: per measurement group, enabled (seed 4.2 flags) and fresh this cycle (every
    amplifier's TxPDOs arrived; each FTS foot / the IMU delivered); NaN where disabled or
    never received.  Shared by :class:`ShmRobotIO` and the TCP mirror's client."""
    enable = flags["enable"]
    motors = epos["motor"]
    first = FIRST_MOTOR_OF_JOINT[_JOINT_HAS_MOTOR]
    fresh = motors["fresh"].astype(bool)
    ever = motors["sequence"] > 0

    def joint_values(field: str, measurement: Measurement) -> np.ndarray:
        out = np.full(N_JOINTS, math.nan)
        if enable[measurement]:
            vals = np.where(ever[first], motors[field][first], math.nan)
            out[_JOINT_HAS_MOTOR] = vals
        return out

    current = np.where(ever, motors["current_a"], math.nan) if enable[Measurement.CURRENT] \
        else np.full(N_MOTORS, math.nan)
    feet = {}
    for k, (side, m) in enumerate((("right", Measurement.FTS_RIGHT),
                                   ("left", Measurement.FTS_LEFT))):
        foot = fts["foot"][k]
        if enable[m] and foot["sequence"] > 0:
            w = foot["wrench"].astype(float)
            feet[side] = Wrench(w[:3].copy(), w[3:].copy())
        else:
            feet[side] = Wrench(_NAN3.copy(), _NAN3.copy())
    if enable[Measurement.IMU] and imu["sequence"] > 0:
        imu_sample = ImuSample(imu["orientation_wxyz"].astype(float).copy(),
                               imu["rate_of_turn_rad_s"].astype(float).copy(),
                               imu["acceleration_m_s2"].astype(float).copy())
    else:
        imu_sample = ImuSample(np.full(4, math.nan), _NAN3.copy(), _NAN3.copy())
    all_fresh = bool(np.all(fresh))
    valid = {
        "encoders": bool(enable[Measurement.ENCODER]) and all_fresh,
        "velocity": bool(enable[Measurement.VELOCITY]) and all_fresh,
        "potentiometers": bool(enable[Measurement.POTENTIOMETER]) and all_fresh,
        "currents": bool(enable[Measurement.CURRENT]) and all_fresh,
        "fts": bool(enable[Measurement.FTS_RIGHT] and enable[Measurement.FTS_LEFT]
                    and fts["foot"]["valid"].all()),
        "imu": bool(enable[Measurement.IMU] and imu["valid"]),
        "safe_state": bool(cycle["safe_state"]),
        # False: the platform's encoder-potentiometer watch put it into its safe state
        "encoder_potentiometer": not (bool(cycle["safe_state"]) and int(cycle["fault"])
                                      == _ENCODER_POTENTIOMETER),
    }
    return SensorSnapshot(
        time_s=float(cycle["time_s"]), sequence=int(cycle["cycle"]),
        joint_position_rad=joint_values("position_rad", Measurement.ENCODER),
        joint_velocity_rad_s=joint_values("velocity_rad_s", Measurement.VELOCITY),
        joint_absolute_rad=joint_values("absolute_rad", Measurement.POTENTIOMETER),
        motor_current_a=current, fts_right=feet["right"], fts_left=feet["left"],
        imu=imu_sample, amplifier_fault=motors["fault"].astype(bool), valid=valid)


class ShmRobotIO(RobotIO):
    """The robot-I/O interface over an attached platform segment.

    ``step_timeout_s``: how long :meth:`step` waits for the drivers' next cycle before
    :class:`DeviceError` (the CAN server stopped or is in its safe state)."""

    def __init__(self, segment: Segment, step_timeout_s: float = 2.0):
        self.segment = segment
        self.control_period_s = segment.period_s
        self.step_timeout_s = step_timeout_s
        flags = segment.read("flags")
        self.mode = AmplifierMode(int(flags["mode"]))
        from aaubot.platform.can.plan import PdoPlan

        plan = PdoPlan(self.mode)
        self.position_mode = plan.position_mode
        self.accepted_modes = plan.accepted_modes
        self.lockstep = bool(flags["lockstep"])
        self._ring = CommandRingWriter(segment)
        self._ring.heartbeat()  # attach: the CAN server starts lockstep cycles now
        self._status = segment.record("servers", ServerRole.CONTROLLER)
        self._last_cycle = 0
        self._closed = False
        self._report(ServerState.RUNNING, "attached")

    def _report(self, state: ServerState, message: str) -> None:
        rec = np.zeros(1, self._status.dtype)[0]
        rec["pid"] = os.getpid()
        rec["heartbeat_ns"] = time.monotonic_ns()
        rec["loops"] = self._last_cycle
        rec["state"] = int(state)
        rec["message"] = message.encode()[:159]
        self._status.write(rec)

    @property
    def cycle(self) -> int:
        return int(self.segment.read("cycle")["cycle"])

    def _wait_cycle_after(self, cycle: int, timeout_s: float,
                          in_safe_state: bool = False) -> np.void | None:
        """The cycle record once it is past ``cycle``.  In the platform's safe state (no
        more cycles) DeviceError, or with ``in_safe_state`` None after one period."""
        t0 = time.monotonic()
        deadline = t0 + timeout_s
        rec = self.segment.record("cycle")
        while True:
            value, _ = rec.read()
            if int(value["cycle"]) > cycle:
                return value
            if value["safe_state"]:
                if in_safe_state:
                    time.sleep(self.control_period_s)
                    return None
                raise DeviceError(f"platform in its safe state: {self.fault_message()}")
            if time.monotonic() > deadline:
                can = self.segment.read("servers", ServerRole.CAN)
                raise DeviceError(f"no driver cycle after {cycle} within {timeout_s:g} s (CAN "
                                  f"server {ServerState(int(can['state'])).name.lower()}: "
                                  f"{bytes(can['message']).decode(errors='replace')})")
            time.sleep(poll_interval_s(20e-6, time.monotonic() - t0))

    def fault_message(self) -> str:
        can = self.segment.read("servers", ServerRole.CAN)
        return bytes(can["message"]).decode(errors="replace") or "no message"

    # ---- RobotIO -----------------------------------------------------------------------
    def read(self) -> SensorSnapshot:
        """The newest cycle's readings (waits for the first cycle after attaching)."""
        if self._last_cycle == 0:
            self._wait_cycle_after(0, self.step_timeout_s * 5)
        seg = self.segment
        cycle = seg.read("cycle")
        snap = snapshot_from_records(seg.read("flags"), cycle, seg.read("epos"),
                                     seg.read("fts"), seg.read("imu"))
        self._last_cycle = snap.sequence
        return snap

    def write(self, command: CommandSet) -> None:
        """Queue ``command`` for the drivers' current cycle.  Each motor has its own mode
        (the mode byte of the control frame, P1): VELOCITY (J.1), the platform's position
        mode (J.2: POSITION, or PROFILE_POSITION when the platform was started in it),
        CURRENT (J.3), DISABLED (all DISABLED = amplifiers off; a single one runs 0 mA, P2).
        Any other mode is refused, naming the motor."""
        if self._closed:
            raise DeviceError("ShmRobotIO is closed")
        modes = np.asarray(command.mode).astype(int)
        accepted = np.array(sorted(int(m) for m in self.accepted_modes))
        bad = np.flatnonzero(~np.isin(modes, accepted))
        if bad.size:
            k = int(bad[0])
            try:
                name = AmplifierMode(int(modes[k])).name
            except ValueError:
                name = str(int(modes[k]))
            raise ConfigError(
                f"motor {MOTORS_BY_INDEX[k].name}: mode {name} is not mapped on this "
                f"platform (its amplifiers take {sorted(m.name for m in self.accepted_modes)}"
                f"; the J.2 frames carry {self.position_mode.name})")
        self._ring.push(command, self._last_cycle)

    def emergency_stop(self, reason: str = "controller") -> None:
        """Quick stop of every amplifier, latched by the CAN server (docs/platform.md)."""
        from aaubot.platform.shm.layout import ESTOP_REASON_BYTES, ESTOP_REQUEST_DTYPE

        prev = self.segment.read("estop_request", 1)
        rec = np.zeros(1, ESTOP_REQUEST_DTYPE)[0]
        rec["request"] = int(prev["request"]) + 1
        rec["stamp_ns"] = time.monotonic_ns()
        rec["reason"] = reason.encode()[:ESTOP_REASON_BYTES - 1]
        self.segment.write("estop_request", rec, 1)

    def step(self) -> None:
        """Wait for the drivers' next cycle (its readings are then in the segment).  In the
        platform's safe state (amplifiers off, no more cycles) it returns after one period:
        the next :meth:`read` gives the last cycle again, flagged ``valid["safe_state"]``
        (and ``valid["encoder_potentiometer"]`` False if the watch tripped), so the
        controller's supervisor trips and the loop ends in its own time.  DeviceError when
        the drivers stop cycling otherwise (``step_timeout_s``)."""
        if self._wait_cycle_after(self._last_cycle, self.step_timeout_s,
                                  in_safe_state=True) is None:
            self._report(ServerState.RUNNING, "platform in its safe state")
            return
        self._last_cycle = self.cycle
        self._report(ServerState.RUNNING, "running")

    def close(self) -> None:
        """Command every amplifier off and detach (the CAN server then disables them)."""
        if self._closed:
            return
        try:
            self._ring.push(CommandSet.disabled(), self._last_cycle)
        finally:
            self._ring.detach()
            self._report(ServerState.STOPPED, "detached")
            self._closed = True


@dataclass(frozen=True)
class PlatformConfig:
    """What :func:`open_platform` starts (defaults: seed rates, position mode)."""

    name: str | None = None  # shared-memory name; default aaubot-<pid>
    period_s: float = 0.004  # seed 250 Hz
    # the position mode the J.2 frames carry (POSITION or PROFILE_POSITION) and the mode the
    # bus budget starts from; commands set each motor's mode (P1)
    mode: AmplifierMode = AmplifierMode.POSITION
    plan: str = "seed"  # TxPDO plan preset
    lockstep: bool = True  # stand-in: the controller's command gates every cycle
    mirror_port: int | None = None  # TCP mirror on 127.0.0.1 (None: no mirror; 0: any)
    seed: int = 0  # the stand-in's virtual robot noise seed
    q0_deg: tuple[float, ...] | None = None  # the stand-in's initial pose (19 angles, deg)
    enable: tuple[Measurement, ...] = tuple(Measurement)
    start_timeout_s: float = 60.0
    # the stand-in's robot (aaubot.platform.servers.simspec.SimSpec: the run's SimConfig,
    # description, floor friction); None: SimConfig(period_s, seed)
    sim: object | None = None
    # the amplifiers' SDO commissioning (aaubot.platform.can.commissioning.Commissioning);
    # None: from ``sim``'s amplifier config if given, else seed Table 7.1 / V2 / 2000 qc
    commissioning: object | None = None


def open_platform(emulate: bool = True, config: PlatformConfig | None = None):
    """Start the stand-in robot and the platform on its devices (the hardware path,
    :class:`~aaubot.platform.standin.EmulatedPlatform`; its encoders count from joint zero
    and are taken as homed, so a run compares with the in-process robot) and return
    ``(robot_io, handle)``: a :class:`ShmRobotIO` and the handle that owns the processes.
    ``handle.close()`` (after ``robot_io.close()``) shuts everything down with the
    amplifiers disabled and returns the shutdown report; ``handle.emulation()`` gives the
    stand-in's view (ground truth, power stages)."""
    if not emulate:
        raise ConfigError("no robot hardware here: open_platform(emulate=True) only; on the "
                          "robot, start `aaubot platform up` with device paths and attach "
                          "with ShmRobotIO(Segment.attach(name))")
    from aaubot.platform.standin import EmulatedPlatform

    handle = EmulatedPlatform.start(config or PlatformConfig(), ideal=True)
    try:
        io = ShmRobotIO(Segment.attach(handle.name))
    except BaseException:
        handle.close()
        raise
    return io, handle


def attach_platform(name: str, require_homed: bool = True, step_timeout_s: float = 5.0,
                    attach: bool = True):
    """Attach to a platform that is already up (``aaubot platform up`` on the robot or on a
    stand-in's device file): its shared memory ``/dev/shm/aaubot-<name>``.  Refuses a
    platform whose encoders are not homed (the segment's ``homing`` record), naming why.
    ``attach=False``: only the checks; returns the :class:`Segment` (close it)."""
    from aaubot.platform.shm.layout import HomingSource, ShmLayoutError

    name = name.removeprefix("/dev/shm/").removeprefix("aaubot-")
    try:
        seg = Segment.attach(name)
    except FileNotFoundError:
        raise DeviceError(f"no platform {name!r} (no /dev/shm/aaubot-{name}): is "
                          "`aaubot platform up` running?") from None
    except ShmLayoutError as exc:
        raise DeviceError(f"platform {name!r}: {exc}") from None
    homing = seg.read("homing")
    if require_homed and not homing["homed"]:
        why = bytes(homing["reason"]).decode(errors="replace") or "homing not finished"
        seg.close()
        raise DeviceError(f"platform {name!r} is not homed ({why}): a walk starts only on "
                          "a homed platform")
    if not attach:
        return seg
    io = ShmRobotIO(seg, step_timeout_s=step_timeout_s)
    io.homing_source = HomingSource(int(homing["source"]))
    return io
