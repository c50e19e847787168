"""Homing at start-up: encoder references from the potentiometers (seed 3.3, 3.5).

The EPOS encoders are relative (they count from 0 at power-up); the joint potentiometers
on the amplifiers' analog input 1 are absolute but noisy (3.5).  Before any amplifier is
enabled for control (between the SDO configuration and the enable of
:meth:`EposDriver.start`), for every actuated joint:

1. read the potentiometer (0x207C.1, mV -> 10-bit code, firmware 10.1) of the joint's first
   amplifier by SDO, round-robin over the joints, for ``window_s`` and at least
   ``min_samples`` readings per joint (robot config ``[homing]``);
2. drop outliers: readings farther than ``mad_k`` robust sigmas from the median
   (sigma = 1.4826 MAD, floored at 0.5 step so that a quantised, quiet signal keeps its
   readings), average the rest;
3. refuse, naming the joint, when a reading sits at an ADC rail (broken wire, shorted
   wiper), when the robust sigma exceeds ``max_sigma_steps`` (a loose wiper), or when the
   angle (config calibration: theta = (code - zero_code) * deg_per_step) lies outside
   Table 5.3 by more than the reading's own uncertainty (half a step + 3 sigma / sqrt(n));
4. reference every motor of the joint (both motors of the dual-motor joints, Table 5.2)
   to that one joint angle: homing mode (0x6060 = 6) with method 35 "actual position"
   (firmware 9.3.12: the present position becomes the Home position 0x2081, the motor
   does not move), Home position = the angle in quadcounts (the motor's gear, C5 sign);
   statusword bit 12 (homing attained) is checked; then back to the plan's mode, power
   stage off again (:meth:`EposDriver.start` enables).

The result (:class:`HomingResult`) goes into the segment's ``homing`` record and the log.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from aaubot.errors import DeviceError
from aaubot.platform.config import ADC_MV_PER_STEP, RobotConfig
from aaubot.robot.description import default_description
from aaubot.robot.joints import ACTUATED, Joint
from aaubot.robot.wiring import motors_of_joint

__all__ = ["HOMING_METHOD_ACTUAL_POSITION", "HomingError", "HomingResult", "JointReading",
           "home_driver", "read_potentiometers", "robust_mean"]

log = logging.getLogger(__name__)
HOMING_METHOD_ACTUAL_POSITION = 35  # firmware 9.3.12
HOMING_MODE = 6  # 0x6060, firmware 9.3
MAD_TO_SIGMA = 1.4826


class HomingError(DeviceError):
    """Homing refused; ``joints`` are the joints at fault (seed numbers)."""

    def __init__(self, message: str, joints: tuple[int, ...]):
        super().__init__(message)
        self.joints = joints


@dataclass(frozen=True)
class JointReading:
    """One joint's averaged potentiometer: code (ADC steps), robust sigma (steps),
    readings kept and dropped, and the angle (rad) through the config's calibration."""

    joint: Joint
    code: float
    sigma_steps: float
    samples: int
    rejected: int
    angle_rad: float
    at_rail: bool


def robust_mean(codes: np.ndarray, mad_k: float) -> tuple[float, float, int, int]:
    """(mean of the inliers, robust sigma, inliers, outliers); inliers within mad_k robust
    sigmas of the median (sigma = 1.4826 MAD, at least 0.5 step)."""
    x = np.asarray(codes, dtype=float)
    med = float(np.median(x))
    sigma = MAD_TO_SIGMA * float(np.median(np.abs(x - med)))
    keep = np.abs(x - med) <= mad_k * max(sigma, 0.5)
    return float(x[keep].mean()), sigma, int(keep.sum()), int((~keep).sum())


def read_potentiometers(read_mv, config: RobotConfig, joints=ACTUATED,
                        clock=time.monotonic, on_round=None) -> dict[Joint, JointReading]:
    """Average each joint's potentiometer over the config's window.  ``read_mv(joint)``
    returns one analog-input reading in mV (an SDO read of 0x207C.1 on the robot)."""
    h = config.homing
    samples: dict[Joint, list[float]] = {j: [] for j in joints}
    t0 = clock()
    while clock() - t0 < h.window_s or min(len(v) for v in samples.values()) < h.min_samples:
        for j in joints:
            samples[j].append(read_mv(j) / ADC_MV_PER_STEP)
        if on_round is not None:
            on_round()
    out = {}
    for j, codes in samples.items():
        x = np.asarray(codes)
        mean, sigma, kept, dropped = robust_mean(x, h.mad_k)
        rail = bool(np.any(x <= h.rail_codes) or np.any(x >= 1023 - h.rail_codes))
        out[j] = JointReading(j, mean, sigma, kept, dropped,
                              config.pot(j).angle_rad(mean), rail)
    return out


def check_readings(readings: dict[Joint, JointReading], config: RobotConfig) -> list[str]:
    """Why each implausible reading is refused (empty: all plausible)."""
    desc = default_description()
    problems = []
    for j, r in readings.items():
        name = f"joint {int(j)} ({j.joint_name})"
        dps = abs(config.pot(j).deg_per_step)
        if r.at_rail:
            problems.append(f"{name}: potentiometer at the ADC rail (code {r.code:.0f}): "
                            "broken wire or shorted wiper")
            continue
        if r.sigma_steps > config.homing.max_sigma_steps:
            problems.append(f"{name}: potentiometer noise {r.sigma_steps:.1f} steps > "
                            f"{config.homing.max_sigma_steps:g} (loose wiper?)")
            continue
        spec = desc.joint(j)
        tol = math.radians(dps * (0.5 + 3.0 * max(r.sigma_steps, 0.5) / math.sqrt(r.samples)))
        if not spec.lower_rad - tol <= r.angle_rad <= spec.upper_rad + tol:
            problems.append(f"{name}: potentiometer angle {math.degrees(r.angle_rad):.2f} deg "
                            f"outside Table 5.3 [{math.degrees(spec.lower_rad):.1f}, "
                            f"{math.degrees(spec.upper_rad):.1f}] deg")
    return problems


@dataclass
class HomingResult:
    """The homed joint angles (19, NaN for the toes) and how they were found."""

    homed: bool
    joint_rad: np.ndarray
    readings: dict[Joint, JointReading] = field(default_factory=dict)
    reason: str = ""
    duration_s: float = 0.0

    def to_json(self) -> dict:
        return {"homed": self.homed,
                "joint_rad": [None if not math.isfinite(v) else round(float(v), 9)
                              for v in self.joint_rad],
                "reason": self.reason or None, "window_s": None if not self.readings else
                round(self.duration_s, 3),
                "samples": {str(int(j)): r.samples for j, r in self.readings.items()},
                "rejected": {str(int(j)): r.rejected for j, r in self.readings.items()
                             if r.rejected}}


def home_driver(driver, config: RobotConfig) -> HomingResult:
    """Home every amplifier of ``driver`` (configured, not yet started); raises
    :class:`HomingError` naming the joints when a reading is refused."""
    from aaubot.platform.can.od import Obj
    from aaubot.platform.can.units import joint_units

    t0 = time.monotonic()
    joints = [j for j in ACTUATED if any(m in driver.motors for m in motors_of_joint(j))]

    def read_mv(j: Joint) -> float:
        first = motors_of_joint(j)[0]
        return float(driver.node(first.node_id).sdo[Obj.ANALOG_INPUTS][1].raw)

    readings = read_potentiometers(read_mv, config, joints)
    q = np.full(19, np.nan)
    problems = check_readings(readings, config)
    if problems:
        bad = tuple(sorted({int(j) for j, r in readings.items()
                            if any(p.startswith(f"joint {int(j)} ") for p in problems)}))
        raise HomingError("homing refused: " + "; ".join(problems), bad)
    mode = int(driver.plan.position_mode)
    for j in joints:
        theta = readings[j].angle_rad
        q[j.index] = theta
        units = joint_units(j)
        for m in motors_of_joint(j):  # both motors of a dual joint: one joint angle
            sdo = driver.node(m.node_id).sdo
            sdo[Obj.MODES_OF_OPERATION].raw = HOMING_MODE
            sdo[Obj.HOMING_METHOD].raw = HOMING_METHOD_ACTUAL_POSITION
            sdo[Obj.HOME_POSITION].raw = units.position_qc(theta)
            for cw in (0x0006, 0x000F, 0x001F):  # shutdown, enable, homing start
                sdo[Obj.CONTROLWORD].raw = cw
            sw = int(sdo[Obj.STATUSWORD].raw)
            sdo[Obj.CONTROLWORD].raw = 0x0006  # power stage off again (start() enables)
            sdo[Obj.MODES_OF_OPERATION].raw = mode
            if not sw & (1 << 12):
                raise HomingError(f"homing refused: node {m.node_id:#04x} ({m.name}) did not "
                                  f"attain homing (statusword {sw:#06x})", (int(j),))
            actual = int(sdo[Obj.POSITION_ACTUAL].raw)
            if actual != units.position_qc(theta):
                raise HomingError(f"homing refused: node {m.node_id:#04x} ({m.name}) reports "
                                  f"{actual} qc after homing to {units.position_qc(theta)}",
                                  (int(j),))
    result = HomingResult(True, q, readings, duration_s=time.monotonic() - t0)
    log.warning("homed %d joints from the potentiometers in %.2f s: %s", len(joints),
                result.duration_s, ", ".join(f"{int(j)}={math.degrees(q[j.index]):.2f}deg"
                                            for j in joints))
    return result
