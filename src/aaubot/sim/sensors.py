"""Sensor models of the virtual robot, each with seeded, configurable noise.

What each sensor gives (SI units; joint vectors in seed order, motor vectors in Table K.1
order of :mod:`aaubot.robot.wiring`):

* relative motor encoders: 2048 pulses per turn, quadrature (4 qc per pulse, seed 3.3),
  on the motor shaft, i.e. through the gear: joint resolution ``2 pi / (8192 G)`` (eq. 3.3
  counts 2048 per turn, i.e. 0.0016 deg at G = 111 without the x4).  Referenced (zeroed) at
  start; the joint angle is the start angle plus the counted motor angle divided by G.
  No noise, only quantisation (an encoder either counts or it does not).
* absolute joint potentiometers on the amplifier's 10-bit analog input (seed 3.5,
  eq. 3.2), spanning the joint's Table 5.3 range: ``code = round((q - lower) / (upper -
  lower) * 1023)``; Gaussian noise (in LSB) before quantisation ("very noisy", seed 3.5).
* motor currents: the amplifier's current (ideal current loop, L_M = 0 as seed 5.3.1)
  plus Gaussian noise, reported in whole mA (object 0x6078).
* six-axis force/torque sensor in each ankle (seed 3.6), in the sensor frame (MJCF sites
  ``right_fts``/``left_fts``, axes of the foot): the wrench the foot (everything below
  the sensor) exerts on the leg above it, i.e. standing still ``F_z`` ~ +(share of the
  body weight minus the foot's weight).  Gaussian noise per axis.
* IMU on the torso (seed 3.8): orientation quaternion (w, x, y, z) of the IMU frame in the
  world, rate of turn (rad/s, IMU frame), specific force (m/s^2, IMU frame, +9.81 up at
  rest).  Noise: Gaussian on rate and acceleration, a small random rotation on the
  orientation.

Noise defaults are documented guesses (deviation V4); :meth:`SensorNoise.none` turns
them all off.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aaubot.sim.amplifier import COUNTS_PER_TURN

POT_BITS = 10
"""Amplifier analog input resolution (seed 3.4, 3.5)."""
POT_MAX_CODE = 2**POT_BITS - 1


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of the Gaussian noise of each sensor (deviation V4)."""

    potentiometer_lsb: float = 1.0
    current_a: float = 0.005
    fts_force_n: float = 1.0
    fts_torque_nm: float = 0.05
    imu_gyro_rad_s: float = 0.005
    imu_accel_m_s2: float = 0.02
    imu_orientation_rad: float = 0.002
    motor_velocity_rad_s: float = 0.0

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not (value >= 0 and np.isfinite(value)):
                raise ValueError(f"SensorNoise.{name} must be finite and >= 0, got {value}")

    @classmethod
    def none(cls) -> SensorNoise:
        return cls(**{k: 0.0 for k in cls.__dataclass_fields__})


def encoder_counts(motor_angle_from_reference_rad: np.ndarray) -> np.ndarray:
    """Quadcounts of a relative encoder (seed 3.3): round(angle * 8192 / 2 pi)."""
    return np.floor(np.asarray(motor_angle_from_reference_rad) * COUNTS_PER_TURN
                    / (2 * np.pi) + 0.5)


def potentiometer_code(q_rad: np.ndarray, lower_rad: np.ndarray, upper_rad: np.ndarray,
                       noise_lsb: np.ndarray | float = 0.0) -> np.ndarray:
    """10-bit code of a potentiometer spanning [lower, upper] (seed eq. 3.2), clipped."""
    x = (np.asarray(q_rad) - lower_rad) / (upper_rad - lower_rad) * POT_MAX_CODE + noise_lsb
    return np.clip(np.floor(x + 0.5), 0, POT_MAX_CODE)


def potentiometer_angle(code: np.ndarray, lower_rad: np.ndarray,
                        upper_rad: np.ndarray) -> np.ndarray:
    """Joint angle of a potentiometer code."""
    return lower_rad + np.asarray(code) / POT_MAX_CODE * (upper_rad - lower_rad)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions (w, x, y, z)."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def small_rotation_quat(rotvec: np.ndarray) -> np.ndarray:
    """Quaternion (w, x, y, z) of a rotation vector (rad)."""
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return np.array([1.0, *(0.5 * np.asarray(rotvec))]) / np.sqrt(1 + 0.25 * angle**2)
    axis = np.asarray(rotvec) / angle
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])


class NoiseSource:
    """All the randomness of one simulation: one seeded PCG64 stream (bit-reproducible)."""

    def __init__(self, seed: int, noise: SensorNoise):
        self.seed = int(seed)
        self.noise = noise
        self.rng = np.random.Generator(np.random.PCG64(self.seed))

    def normal(self, sigma: float, shape: int | tuple[int, ...]) -> np.ndarray:
        """Zero-mean Gaussian samples; always draws, so the stream does not depend on which
        sigmas are zero (zero sigma gives exact zeros)."""
        return sigma * self.rng.standard_normal(shape)


__all__ = ["POT_BITS", "POT_MAX_CODE", "NoiseSource", "SensorNoise", "encoder_counts",
           "potentiometer_angle", "potentiometer_code", "quat_mul", "small_rotation_quat"]
