"""The robot-I/O interface: what the control loop sees of a robot, real or virtual.

Two implementations: the in-process virtual robot (``aaubot.sim``) and the platform's
shared memory fed by driver processes (``aaubot.platform``).  The controllers never know
which one they talk to.  SI units; joint vectors in seed order 1..19, motor vectors in
the Table K.1 order of :mod:`aaubot.robot.wiring`.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from aaubot.robot.joints import N_JOINTS
from aaubot.robot.wiring import N_MOTORS


class AmplifierMode(IntEnum):
    """EPOS modes of operation (object 0x6060 values, firmware specification)."""

    PROFILE_POSITION = 1
    PROFILE_VELOCITY = 3
    POSITION = -1
    VELOCITY = -2
    CURRENT = -3
    DISABLED = 0  # not an EPOS mode: amplifier switched off (power stage disabled)


@dataclass(frozen=True)
class Wrench:
    """Force (N) and moment (N m) in a sensor frame."""

    force_n: np.ndarray
    moment_nm: np.ndarray

    def as_array(self) -> np.ndarray:
        return np.concatenate([self.force_n, self.moment_nm])


@dataclass(frozen=True)
class ImuSample:
    """Orientation (quaternion w, x, y, z of the IMU frame in the world), rate of turn
    (rad/s, IMU frame) and specific force (m/s^2, IMU frame, includes gravity)."""

    orientation_wxyz: np.ndarray
    rate_of_turn_rad_s: np.ndarray
    acceleration_m_s2: np.ndarray


@dataclass(frozen=True)
class SensorSnapshot:
    """Everything the control loop may read at one tick.

    ``joint_position_rad`` comes from the motor encoders (relative, referenced at start-up);
    ``joint_absolute_rad`` from the joint potentiometers.  Fields a backend cannot provide
    are NaN; ``valid`` tells per measurement group whether it is fresh.
    """

    time_s: float
    sequence: int
    joint_position_rad: np.ndarray  # (19,)
    joint_velocity_rad_s: np.ndarray  # (19,)
    joint_absolute_rad: np.ndarray  # (19,)
    motor_current_a: np.ndarray  # (23,)
    fts_right: Wrench
    fts_left: Wrench
    imu: ImuSample
    amplifier_fault: np.ndarray  # (23,) bool
    valid: dict[str, bool] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name, n in (("joint_position_rad", N_JOINTS), ("joint_velocity_rad_s", N_JOINTS),
                        ("joint_absolute_rad", N_JOINTS), ("motor_current_a", N_MOTORS),
                        ("amplifier_fault", N_MOTORS)):
            if np.shape(getattr(self, name)) != (n,):
                raise ValueError(f"SensorSnapshot.{name} must have shape ({n},)")


@dataclass(frozen=True)
class CommandSet:
    """One tick of commands, per motor (23): the mode and the set-point for that mode.

    ``position_rad`` and ``velocity_rad_s`` are *joint-side* set-points (the driver converts
    to quadcounts/rpm through the gear); ``current_a`` is the motor current.  Both motors
    of a dual joint may carry different currents (load sharing).
    """

    mode: np.ndarray  # (23,) AmplifierMode values
    position_rad: np.ndarray  # (23,)
    velocity_rad_s: np.ndarray  # (23,)
    current_a: np.ndarray  # (23,)

    def __post_init__(self) -> None:
        for name in ("mode", "position_rad", "velocity_rad_s", "current_a"):
            v = getattr(self, name)
            if getattr(v, "shape", None) != (N_MOTORS,) and np.shape(v) != (N_MOTORS,):
                raise ValueError(f"CommandSet.{name} must have shape ({N_MOTORS},)")
        # fast path (every control tick builds one): a sum of squares is finite only if
        # every element is; overflow or a non-finite value falls through to the exact check
        p, v, c = self.position_rad, self.velocity_rad_s, self.current_a
        try:
            if math.isfinite(p @ p + v @ v + c @ c):
                return
        except TypeError:  # not arrays (lists): the exact check below converts
            pass
        for name, x in (("position_rad", p), ("velocity_rad_s", v), ("current_a", c)):
            if not np.all(np.isfinite(np.asarray(x, dtype=float))):
                raise ValueError(f"CommandSet.{name} contains NaN or inf")

    @classmethod
    def disabled(cls) -> CommandSet:
        z = np.zeros(N_MOTORS)
        return cls(np.full(N_MOTORS, int(AmplifierMode.DISABLED)), z, z.copy(), z.copy())


class RobotIO(abc.ABC):
    """A robot the control loop can run: read a snapshot, write a command set, step."""

    control_period_s: float

    @abc.abstractmethod
    def read(self) -> SensorSnapshot:
        """The newest sensor values."""

    @abc.abstractmethod
    def write(self, command: CommandSet) -> None:
        """Queue the commands for the next period."""

    @abc.abstractmethod
    def step(self) -> None:
        """Advance one control period: the simulator integrates (lockstep); the platform
        waits for the next cycle of the drivers."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release resources; leave the amplifiers disabled."""
