"""Joint-side SI units <-> EPOS units (quadcounts, rpm, mA, mV) through the gear.

Sign convention: a positive motor turn moves the joint in the seed's positive direction
(seed angle convention, :mod:`aaubot.robot.description`).  The real harness may reverse
a motor; the sign is a field of :class:`JointUnits` (default +1, deviation C5).

* position: q_qc = sign * G * theta_rad * 4 * 2048 / (2 pi)   (encoder 2048 pulses, seed 3.3)
* velocity: n_rpm = sign * G * omega_rad_s * 60 / (2 pi)
* current: i_mA = 1000 * i_A (motor current; both motors of a dual joint carry their own)
* potentiometer: 10-bit ADC of the EPOS analog input 1 (firmware 10.1, 4.88 mV/step);
  joint angle 0 at mid-scale, 100 deg over the full 1024 steps (seed eq. 3.2: 95 deg + 5 deg
  margin over 2^10; the seed prints 0.01 deg per step, the quotient is 0.098 deg; C6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

from aaubot.platform.can.od import ANALOG_INPUT_MV_PER_LSB, QUADCOUNTS_PER_TURN
from aaubot.robot.description import default_description
from aaubot.robot.joints import Joint

POT_SPAN_RAD = math.radians(95.0 + 5.0)
"""Potentiometer range mapped onto the 10-bit ADC (seed eq. 3.2)."""
POT_STEPS = 1024
POT_CENTRE_CODE = 512
POT_RAD_PER_STEP = POT_SPAN_RAD / POT_STEPS


@dataclass(frozen=True)
class JointUnits:
    """Conversion factors of one joint's motors (gear ratio from seed Table 5.2)."""

    joint: Joint
    gear_ratio: float
    sign: int = 1

    def __post_init__(self) -> None:
        if self.sign not in (1, -1):
            raise ValueError(f"{self.joint.joint_name}: motor sign must be +-1")
        if not self.gear_ratio > 0:
            raise ValueError(f"{self.joint.joint_name}: gear ratio must be > 0")

    @property
    def qc_per_rad(self) -> float:
        """Motor quadcounts per joint radian: G * 8192 / (2 pi)."""
        return self.sign * self.gear_ratio * QUADCOUNTS_PER_TURN / (2 * math.pi)

    @property
    def rpm_per_rad_s(self) -> float:
        """Motor rpm per joint rad/s: G * 60 / (2 pi)."""
        return self.sign * self.gear_ratio * 60.0 / (2 * math.pi)

    def position_qc(self, theta_rad: float) -> int:
        return _clamp_i32(round(theta_rad * self.qc_per_rad))

    def position_rad(self, qc: int) -> float:
        return qc / self.qc_per_rad

    def velocity_rpm(self, omega_rad_s: float) -> int:
        return _clamp_i32(round(omega_rad_s * self.rpm_per_rad_s))

    def velocity_rad_s(self, rpm: int) -> float:
        return rpm / self.rpm_per_rad_s

    def current_ma(self, current_a: float) -> int:
        return max(-32768, min(32767, round(self.sign * current_a * 1000.0)))

    def current_a(self, ma: int) -> float:
        return self.sign * ma / 1000.0


def pot_code_of_angle(theta_rad: float) -> int:
    """10-bit potentiometer code of a joint angle (mid-scale = 0 rad; clipped to 0..1023)."""
    return max(0, min(POT_STEPS - 1, POT_CENTRE_CODE + round(theta_rad / POT_RAD_PER_STEP)))


def pot_mv_of_code(code: int) -> int:
    """Analog input voltage the EPOS reports for an ADC code (object 0x207C.1, mV)."""
    return round(code * ANALOG_INPUT_MV_PER_LSB)


def pot_angle_of_mv(mv: int) -> float:
    """Joint angle from the analog input voltage, rad."""
    return (mv / ANALOG_INPUT_MV_PER_LSB - POT_CENTRE_CODE) * POT_RAD_PER_STEP


@cache
def joint_units(joint: Joint) -> JointUnits:
    spec = default_description().joint(joint)
    if spec.gear_ratio is None:
        raise ValueError(f"{joint.joint_name} is not actuated")
    return JointUnits(joint, spec.gear_ratio)


def _clamp_i32(v: int) -> int:
    return max(-(2**31), min(2**31 - 1, int(v)))


__all__ = ["JointUnits", "POT_RAD_PER_STEP", "joint_units", "pot_angle_of_mv",
           "pot_code_of_angle", "pot_mv_of_code"]
