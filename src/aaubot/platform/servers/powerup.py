"""The stand-in robot's power-up imperfections (``aaubot platform emulate``).

A real AAU-BOT1 at power-up (seed 3.3, 3.5, ch. 9):

* the motor encoders are relative: every counter starts at 0 wherever the joints stand;
* the joint potentiometers are absolute but imperfect: a zero offset and a gain error per
  joint (the mounting; what ``aaubot calibrate pots`` finds), noise ("very noisy
  measurements", 3.5) and a slow drift ("seems to drift over time", ch. 9).

:class:`PowerUpModel` is that, seeded and configurable, applied in the emulator layer (the
in-process :class:`~aaubot.sim.robot.VirtualRobot` keeps its ideal homing).  The 10-bit
code of joint j at true angle theta (deg) and model time t (s):

    code = round(zero_code_j + (gain_j * theta + drift_rate_j * t) / deg_per_step + n),
    n ~ N(0, noise_steps^2), clipped to 0..1023

with ``deg_per_step`` the seed's 100/1024 deg (eq. 3.2, C6).  So the true calibration is
``zero_code_j`` and ``deg_per_step / gain_j`` (:meth:`true_calibration`); the platform's
checked-in file assumes 512 and 100/1024 until ``calibrate pots`` has run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from aaubot.platform.config import SEED_DEG_PER_STEP, SEED_ZERO_CODE, PotCalibration
from aaubot.robot.joints import ACTUATED, Joint

__all__ = ["PowerUpModel"]


@dataclass
class PowerUpModel:
    """Hidden potentiometer errors and the encoders' power-up zero of the stand-in robot.

    ``zero_offset_steps_rms``, ``gain_error_rms``: spread of the per-joint zero offset (ADC
    steps) and relative gain error, drawn with ``seed``; ``noise_steps_rms``: noise per
    reading; ``drift_deg_per_s``: per joint (19, deg/s of model time; default 0)."""

    seed: int = 0
    zero_offset_steps_rms: float = 20.0
    gain_error_rms: float = 0.01
    noise_steps_rms: float = 1.0
    drift_deg_per_s: np.ndarray = field(default_factory=lambda: np.zeros(19))

    def __post_init__(self) -> None:
        for name in ("zero_offset_steps_rms", "gain_error_rms", "noise_steps_rms"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"PowerUpModel.{name} must be finite and >= 0, got {v}")
        self.drift_deg_per_s = np.asarray(self.drift_deg_per_s, dtype=float).reshape(19)
        rng = np.random.default_rng(self.seed)
        self.zero_code = np.clip(SEED_ZERO_CODE + rng.normal(0.0, self.zero_offset_steps_rms,
                                                              19), 64, 960)
        self.gain = 1.0 + rng.normal(0.0, self.gain_error_rms, 19)
        self._noise = np.random.default_rng([self.seed, 0x9075])

    def true_calibration(self, joint: Joint) -> PotCalibration:
        """The calibration that turns this robot's codes into its joint angles (noise and
        drift aside): what ``calibrate pots`` should find."""
        j = joint.index
        return PotCalibration(joint, float(self.zero_code[j]),
                              float(SEED_DEG_PER_STEP / self.gain[j]))

    def code(self, joint_index: int, theta_rad: float, t_s: float) -> int:
        """One 10-bit reading of joint ``joint_index`` (0..18) at true angle and model time."""
        deg = self.gain[joint_index] * math.degrees(theta_rad) \
            + self.drift_deg_per_s[joint_index] * t_s
        x = self.zero_code[joint_index] + deg / SEED_DEG_PER_STEP
        if self.noise_steps_rms:
            x += self._noise.normal(0.0, self.noise_steps_rms)
        return int(min(1023, max(0, math.floor(x + 0.5))))

    def describe(self) -> dict:
        """The hidden values (for the truth file; the platform never reads them)."""
        return {"seed": self.seed, "noise_steps_rms": self.noise_steps_rms,
                "potentiometers": {str(int(j)): {
                    "zero_code": float(self.zero_code[j.index]),
                    "deg_per_step": float(SEED_DEG_PER_STEP / self.gain[j.index]),
                    "drift_deg_per_s": float(self.drift_deg_per_s[j.index])}
                    for j in ACTUATED}}
