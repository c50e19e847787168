"""Pluggable signal sources for the serial device emulators.

A source is a plain callable of the device time in seconds.  The virtual robot will
supply real ones later; the synthetic ones here are smooth, seeded and physically
consistent enough to exercise drivers and calibration:

* :data:`BridgeSource` ``t -> (channel A, channel B)`` in mV/V for one amplifier
  (shear bridge on A, bending bridge on B, seed 4.7.1);
* :data:`WrenchSource` ``t -> (6,)`` wrench in the FTS frame (N, N m), turned into the
  three amplifiers' bridge signals by :class:`FootBridgeSignals` through the inverse of a
  calibration (what a sensor with that calibration outputs);
* :data:`ImuSource` ``t -> ImuSample``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from aaubot.platform.calibration import FtsCalibration, ThreeBeamSensor
from aaubot.platform.serial.fts_layout import channel_indices
from aaubot.robotio.interface import ImuSample

__all__ = ["BridgeSource", "WrenchSource", "ImuSource", "AMPLIFIER_FULL_SCALE_MV_PER_V",
           "COUNTS_FULL_SCALE", "counts_to_mv_per_v", "mv_per_v_to_counts",
           "FootBridgeSignals", "synthetic_wrench_source", "synthetic_imu_source",
           "constant_bridge_source"]

BridgeSource = Callable[[float], tuple[float, float]]
WrenchSource = Callable[[float], np.ndarray]
ImuSource = Callable[[float], ImuSample]

AMPLIFIER_FULL_SCALE_MV_PER_V = 2.0
"""Bridge signal that maps to +32767 counts.  The seed's amplifier spans 0.35..3 mV/V
(3.6.3); the range it was set to is not given: 2 mV/V is assumed (S4)."""
COUNTS_FULL_SCALE = 32767


def mv_per_v_to_counts(value_mv_per_v: float) -> float:
    return value_mv_per_v / AMPLIFIER_FULL_SCALE_MV_PER_V * COUNTS_FULL_SCALE


def counts_to_mv_per_v(counts: float) -> float:
    return counts * AMPLIFIER_FULL_SCALE_MV_PER_V / COUNTS_FULL_SCALE


def constant_bridge_source(a_mv_per_v: float = 0.0, b_mv_per_v: float = 0.0) -> BridgeSource:
    return lambda t: (a_mv_per_v, b_mv_per_v)


class FootBridgeSignals:
    """Bridge signals of the three amplifiers of one FTS from a wrench source.

    counts = C^-1 (wrench - c0) (inverse of eq. 3.4 with offset), then mV/V.
    ``for_beam(k)`` is the :data:`BridgeSource` of I-beam k's amplifier.
    """

    def __init__(self, wrench_source: WrenchSource, calibration: FtsCalibration | None = None):
        self.wrench_source = wrench_source
        self.calibration = calibration or ThreeBeamSensor().calibration()
        self._inverse = np.linalg.inv(self.calibration.matrix)

    def counts(self, t: float) -> np.ndarray:
        """Unquantised counts [vb1 vs1 vb2 vs2 vb3 vs3] at time t."""
        return self._inverse @ (np.asarray(self.wrench_source(t), float) - self.calibration.offset)

    def for_beam(self, beam: int) -> BridgeSource:
        ia, ib = channel_indices(beam)
        inverse = self._inverse
        offset = self.calibration.offset
        source = self.wrench_source

        def bridge(t: float) -> tuple[float, float]:
            w = np.asarray(source(t), float) - offset
            a = float(inverse[ia] @ w)
            b = float(inverse[ib] @ w)
            return counts_to_mv_per_v(a), counts_to_mv_per_v(b)

        return bridge


def synthetic_wrench_source(seed: int = 0, *, weight_n: float = 68.47 * 9.81 / 2) -> WrenchSource:
    """Half the seed's 68.47 kg robot standing on a foot (Fz = -weight), swaying: each
    axis a seeded sine of 0.2-1.5 Hz.  Amplitudes (N, N m): 20, 20, 60, 8, 10, 1."""
    rng = np.random.default_rng(seed)
    mean = np.array([0.0, 0.0, -weight_n, 0.0, 0.0, 0.0])
    amplitude = np.array([20.0, 20.0, 60.0, 8.0, 10.0, 1.0])
    freq_hz = rng.uniform(0.2, 1.5, 6)
    phase = rng.uniform(0.0, 2 * math.pi, 6)

    def wrench(t: float) -> np.ndarray:
        return mean + amplitude * np.sin(2 * math.pi * freq_hz * t + phase)

    return wrench


def synthetic_imu_source(seed: int = 0, *, gravity_m_s2: float = 9.81) -> ImuSource:
    """Torso sway: roll 2 deg and pitch 1.5 deg sines (seeded frequencies), yaw fixed.

    Orientation R(t) (IMU -> world, ENU); rate of turn in the IMU frame from
    R(t)^T R(t + h) by central difference (h = 1e-4 s, error ~ h^2); specific force
    R^T (0, 0, g) (the torso's own acceleration is left out)."""
    rng = np.random.default_rng(seed)
    f_roll, f_pitch = rng.uniform(0.2, 0.8, 2)
    ph_roll, ph_pitch = rng.uniform(0.0, 2 * math.pi, 2)
    h = 1e-4

    def rot(t: float) -> Rotation:
        roll = math.radians(2.0) * math.sin(2 * math.pi * f_roll * t + ph_roll)
        pitch = math.radians(1.5) * math.sin(2 * math.pi * f_pitch * t + ph_pitch)
        return Rotation.from_euler("ZYX", [0.0, pitch, roll])

    def sample(t: float) -> ImuSample:
        r = rot(t)
        omega = (rot(t - h).inv() * rot(t + h)).as_rotvec() / (2 * h)
        x, y, z, w = r.as_quat()
        acc = r.inv().apply([0.0, 0.0, gravity_m_s2])
        return ImuSample(np.array([w, x, y, z]), omega, acc)

    return sample
