"""Supervisor (seed 7.5): every command passes here before it reaches the amplifiers.

Layers of the seed, and what we add (deviation K7):

1. **Software limits** -- position set-points are clamped to Table 5.3 (less
   ``limit_margin_deg``), currents to the amplifier's current limit (D7).
2. **Following error** -- the EPOS puts itself into fault when its position error exceeds
   the window (object 0x6065, the seed's 2000 ticks); the supervisor sees the fault bit of
   the snapshot, and checks the same window itself for the motors in ``POSITION`` or
   ``VELOCITY`` mode against the last set-point (the EPOS does not watch velocity mode).
3. **Potentiometer circuit** -- :class:`PotentiometerCircuit` emulates the hardware
   circuit: a joint whose potentiometer reads outside its permitted range (Table 5.3 +-
   ``potentiometer_tolerance_deg``) has its amplifiers switched off, whatever the software
   commands.
4. **Non-finite commands** (NaN/inf from any controller) are never sent.
5. **Watchdog** -- stale sensor data (sequence number or time not advancing, or a
   measurement group flagged invalid) for ``watchdog_ticks`` ticks.
6. **Encoder-potentiometer disagreement** (issue 16, deviation H3) -- the platform's CAN
   server compares each joint's potentiometer with its encoder and goes to its safe state
   (every amplifier off) when they disagree beyond its band; the snapshot says so
   (``valid["encoder_potentiometer"]`` False) and the supervisor trips with this reason,
   action ``DISABLE`` (the amplifiers are off already: nothing can hold).

Every trip latches, is logged with its reason (:class:`Trip`) and leads to a defined
:class:`SafeState`: ``HOLD`` -- every healthy joint's motor 1 holds in position mode (the
measured angle at the trip, or the last set-point when the measurements are stale), the
second motors of the dual joints off; faulted or cut amplifiers off -- or ``DISABLE`` --
every amplifier off.  Only :meth:`Supervisor.reset` clears a trip.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from aaubot.control.posture import MOTOR_JOINT, SLAVE
from aaubot.errors import ConfigError
from aaubot.robot.description import MOTORS, RobotDescription, default_description
from aaubot.robot.joints import Joint
from aaubot.robot.wiring import MOTORS_BY_INDEX, N_MOTORS
from aaubot.robotio.interface import AmplifierMode, CommandSet, SensorSnapshot

ENCODER_COUNTS_PER_TURN = 2048 * 4
"""Motor encoder quadcounts per turn (seed 3.3: 2048 pulses, quadrature), the unit of the
EPOS following-error window."""
POSITION_MODES = (int(AmplifierMode.POSITION), int(AmplifierMode.PROFILE_POSITION))


class SafeState(Enum):
    HOLD = "hold"
    DISABLE = "disable"


class TripReason(Enum):
    NONFINITE_COMMAND = "non-finite command"
    STALE_SENSOR_DATA = "stale sensor data"
    FOLLOWING_ERROR = "following error"
    POTENTIOMETER = "potentiometer out of range"
    AMPLIFIER_FAULT = "amplifier fault"
    ENCODER_POTENTIOMETER = "encoder-potentiometer disagreement"


@dataclass(frozen=True)
class Trip:
    """One supervisor trip: when, why, which motors, what it did."""

    time_s: float
    tick: int
    reason: TripReason
    detail: str
    action: SafeState
    motors: tuple[int, ...] = ()

    def to_json(self) -> dict:
        return {"time_s": self.time_s, "tick": self.tick, "reason": self.reason.value,
                "detail": self.detail, "action": self.action.value,
                "motors": [MOTORS_BY_INDEX[k].name for k in self.motors]}


def _safe_state(value: str, key: str) -> SafeState:
    try:
        return SafeState(str(value))
    except ValueError:
        raise ConfigError(f"control.supervisor.{key} = {value!r}; choose hold or disable") \
            from None


@dataclass(frozen=True)
class SupervisorConfig:
    limit_margin_rad: float = 0.0
    following_error_qc: float = 2000.0
    velocity_mode_window_qc: float = 8000.0
    potentiometer_tolerance_rad: float = np.radians(2.0)
    watchdog_ticks: int = 3
    actions: dict = field(default_factory=lambda: {
        TripReason.NONFINITE_COMMAND: SafeState.HOLD,
        TripReason.STALE_SENSOR_DATA: SafeState.HOLD,
        TripReason.FOLLOWING_ERROR: SafeState.HOLD,
        TripReason.POTENTIOMETER: SafeState.DISABLE,
        TripReason.AMPLIFIER_FAULT: SafeState.HOLD,
        TripReason.ENCODER_POTENTIOMETER: SafeState.DISABLE})

    @classmethod
    def from_dict(cls, d: dict) -> SupervisorConfig:
        if int(d["watchdog_ticks"]) < 1:
            raise ConfigError("control.supervisor.watchdog_ticks must be >= 1")
        return cls(np.radians(float(d["limit_margin_deg"])), float(d["following_error_qc"]),
                   float(d["velocity_mode_window_qc"]),
                   np.radians(float(d["potentiometer_tolerance_deg"])), int(d["watchdog_ticks"]),
                   {TripReason.NONFINITE_COMMAND: _safe_state(d["nonfinite_action"],
                                                              "nonfinite_action"),
                    TripReason.STALE_SENSOR_DATA: _safe_state(d["stale_action"], "stale_action"),
                    TripReason.FOLLOWING_ERROR: _safe_state(d["following_error_action"],
                                                            "following_error_action"),
                    TripReason.POTENTIOMETER: _safe_state(d["potentiometer_action"],
                                                          "potentiometer_action"),
                    TripReason.AMPLIFIER_FAULT: _safe_state(d["amplifier_fault_action"],
                                                            "amplifier_fault_action"),
                    # the platform has switched every amplifier off: no choice to make
                    TripReason.ENCODER_POTENTIOMETER: SafeState.DISABLE})


class PotentiometerCircuit:
    """Layer 3: the hardware cut-off.  ``cut(snapshot)`` -> (23,) bool of motors switched off
    (latched until :meth:`reset`, as a relay would be)."""

    def __init__(self, lower_rad: np.ndarray, upper_rad: np.ndarray, tolerance_rad: float):
        self.lower = lower_rad - tolerance_rad
        self.upper = upper_rad + tolerance_rad
        self.reset()

    def reset(self) -> None:
        self.off = np.zeros(N_MOTORS, dtype=bool)

    def cut(self, snap: SensorSnapshot) -> np.ndarray:
        q = snap.joint_absolute_rad  # NaN (no potentiometer) compares False: never cut
        bad_joint = (q < self.lower) | (q > self.upper)
        self.off |= bad_joint[MOTOR_JOINT]
        return self.off


class Supervisor:
    """Latching supervisor; :meth:`filter` turns the controllers' proposal into the command
    that is sent."""

    def __init__(self, config: SupervisorConfig | None = None,
                 desc: RobotDescription | None = None):
        self.config = config or SupervisorConfig()
        self.desc = desc or default_description()
        m = self.config.limit_margin_rad
        self.lower_motor = self.desc.lower_rad[MOTOR_JOINT] + m
        self.upper_motor = self.desc.upper_rad[MOTOR_JOINT] - m
        self.gear_motor = np.array([self.desc.joint(s.joint).gear_ratio for s in MOTORS_BY_INDEX])
        self.current_limit_a = np.array([MOTORS[self.desc.joint(s.joint).motor].max_current_a
                                         for s in MOTORS_BY_INDEX])
        self.qc_per_joint_rad = self.gear_motor * ENCODER_COUNTS_PER_TURN / (2 * np.pi)
        self.circuit = PotentiometerCircuit(self.desc.lower_rad, self.desc.upper_rad,
                                            self.config.potentiometer_tolerance_rad)
        self.reset()

    def reset(self) -> None:
        self.trip: Trip | None = None
        self.log: list[Trip] = []
        self.circuit.reset()
        self._last_seq: int | None = None
        self._last_time: float | None = None
        self._stale = 0
        self._last_command: CommandSet | None = None
        self._window_qc = np.full(N_MOTORS, np.inf)  # following-error window per motor
        self._hold_position: np.ndarray | None = None
        self._dead = np.zeros(N_MOTORS, dtype=bool)
        self._any_dead = False
        self.clamped_ticks = 0
        self.tick = 0

    @property
    def tripped(self) -> bool:
        return self.trip is not None

    # --- checks ------------------------------------------------------------------------
    def _watchdog(self, snap: SensorSnapshot) -> str | None:
        fresh = (self._last_seq is None or snap.sequence > self._last_seq) and \
                (self._last_time is None or snap.time_s > self._last_time)
        invalid = [k for k in ("encoders", "fts", "imu") if snap.valid.get(k, True) is False]
        if fresh and not invalid:
            self._stale = 0
        else:
            self._stale += 1
        self._last_seq, self._last_time = snap.sequence, snap.time_s
        if self._stale >= self.config.watchdog_ticks:
            what = f"invalid {', '.join(invalid)}" if invalid else \
                f"sequence {snap.sequence} / time {snap.time_s:.4f} s not advancing"
            return f"{what} for {self._stale} ticks"
        return None

    def _following_error(self, snap: SensorSnapshot) -> tuple[str, tuple[int, ...]] | None:
        last = self._last_command
        if last is None:
            return None
        q = snap.joint_position_rad[MOTOR_JOINT]
        err_qc = np.abs(last.position_rad - q) * self.qc_per_joint_rad  # NaN compares False
        bad = err_qc > self._window_qc  # the last command's windows (inf: not checked)
        if not bad.any():
            return None
        k = int(np.flatnonzero(bad)[0])
        window = self.config.velocity_mode_window_qc \
            if last.mode[k] == int(AmplifierMode.VELOCITY) else self.config.following_error_qc
        return (f"{MOTORS_BY_INDEX[k].name}: {err_qc[k]:.0f} qc > window {window:.0f} qc",
                tuple(int(i) for i in np.flatnonzero(bad)))

    def _raise(self, snap: SensorSnapshot, reason: TripReason, detail: str,
               motors: tuple[int, ...] = ()) -> None:
        if self.trip is not None:
            return
        action = self.config.actions[reason]
        self.trip = Trip(float(snap.time_s), self.tick, reason, detail, action, motors)
        self.log.append(self.trip)
        q = snap.joint_position_rad[MOTOR_JOINT]
        fallback = self._last_command.position_rad if self._last_command is not None else q
        stale = reason is TripReason.STALE_SENSOR_DATA
        self._hold_position = np.where(np.isfinite(q) & (not stale), q,
                                       np.nan_to_num(fallback))

    # --- the filter ---------------------------------------------------------------------
    def filter(self, snap: SensorSnapshot, mode: np.ndarray, position_rad: np.ndarray,
               velocity_rad_s: np.ndarray, current_a: np.ndarray) -> CommandSet:
        """The command to send for this tick's proposal (arrays of 23, not modified)."""
        self.tick += 1
        if snap.valid.get("encoder_potentiometer", True) is False:  # first: the cause
            self._raise(snap, TripReason.ENCODER_POTENTIOMETER, _disagreement(snap))
        stale = self._watchdog(snap)
        if stale is not None:
            self._raise(snap, TripReason.STALE_SENSOR_DATA, stale)
        faults = snap.amplifier_fault
        if faults.any():
            faults = np.asarray(faults, dtype=bool)
            ks = tuple(int(k) for k in np.flatnonzero(faults))
            self._raise(snap, TripReason.AMPLIFIER_FAULT,
                        "amplifier fault on " + ", ".join(MOTORS_BY_INDEX[k].name for k in ks)
                        + " (e.g. following error window 0x6065)", ks)
            self._dead |= faults
        fe = self._following_error(snap)
        if fe is not None:
            self._raise(snap, TripReason.FOLLOWING_ERROR, fe[0], fe[1])
            self._dead[list(fe[1])] = True
        cut = self.circuit.cut(snap)
        any_cut = bool(cut.any())
        if any_cut and not (self.trip is not None
                              and self.trip.reason is TripReason.POTENTIOMETER):
            new = cut & ~self._dead
            if new.any():
                ks = tuple(int(k) for k in np.flatnonzero(new))
                joints = sorted({MOTORS_BY_INDEX[k].joint for k in ks})
                detail = "; ".join(
                    f"joint {int(j)} ({j.joint_name}) at "
                    f"{np.degrees(snap.joint_absolute_rad[j.index]):.2f} deg outside "
                    f"[{np.degrees(self.desc.joint(j).lower_rad):.1f}, "
                    f"{np.degrees(self.desc.joint(j).upper_rad):.1f}] deg" for j in joints)
                self._raise(snap, TripReason.POTENTIOMETER, detail, ks)
        self._dead |= cut
        self._any_dead = bool(self._dead.any())
        finite = bool(np.isfinite(position_rad.sum() + velocity_rad_s.sum() + current_a.sum()))
        if not finite and self.trip is None:
            bad = [MOTORS_BY_INDEX[k].name for k in range(N_MOTORS)
                   if not (np.isfinite(position_rad[k]) and np.isfinite(velocity_rad_s[k])
                           and np.isfinite(current_a[k]))]
            self._raise(snap, TripReason.NONFINITE_COMMAND,
                        "NaN/inf set-point for " + ", ".join(bad))
        if self.trip is not None:
            cmd = self._safe_command()
        else:
            cmd = self._limited(mode, position_rad, velocity_rad_s, current_a)
        self._last_command = cmd
        self._window_qc = np.where(cmd.mode == int(AmplifierMode.POSITION),
                                   self.config.following_error_qc,
                                   np.where(cmd.mode == int(AmplifierMode.VELOCITY),
                                            self.config.velocity_mode_window_qc, np.inf))
        return cmd

    def _limited(self, mode, position_rad, velocity_rad_s, current_a) -> CommandSet:
        """Layer 1 (and the current limit); hardware-cut motors off."""
        pos = np.minimum(np.maximum(position_rad, self.lower_motor), self.upper_motor)
        if (pos != position_rad).any():
            self.clamped_ticks += 1
        cur = np.minimum(np.maximum(current_a, -self.current_limit_a), self.current_limit_a)
        m = np.array(mode, dtype=int)
        if self._any_dead:
            m[self._dead] = int(AmplifierMode.DISABLED)
        return CommandSet(m, pos, np.array(velocity_rad_s, dtype=float), cur)

    def _safe_command(self) -> CommandSet:
        z = np.zeros(N_MOTORS)
        if self.trip is None or self.trip.action is SafeState.DISABLE:
            return CommandSet.disabled()
        m = np.full(N_MOTORS, int(AmplifierMode.POSITION))
        m[SLAVE] = int(AmplifierMode.DISABLED)
        m[self._dead] = int(AmplifierMode.DISABLED)
        hold = np.clip(self._hold_position, self.lower_motor, self.upper_motor)
        return CommandSet(m, hold, z, z.copy())


def _disagreement(snap: SensorSnapshot) -> str:
    """The joint whose potentiometer and encoder disagree most in this snapshot."""
    d = snap.joint_absolute_rad - snap.joint_position_rad
    if not np.isfinite(d).any():
        return "the platform's encoder-potentiometer watch tripped (no readings)"
    j = int(np.nanargmax(np.abs(d)))
    joint = list(Joint)[j]  # seed order: index j is joint j + 1
    return (f"the platform's encoder-potentiometer watch tripped: joint {int(joint)} "
            f"({joint.joint_name}) potentiometer {np.degrees(snap.joint_absolute_rad[j]):.2f} "
            f"deg, encoder {np.degrees(snap.joint_position_rad[j]):.2f} deg")


__all__ = ["ENCODER_COUNTS_PER_TURN", "PotentiometerCircuit", "SafeState", "Supervisor",
           "SupervisorConfig", "Trip", "TripReason"]
