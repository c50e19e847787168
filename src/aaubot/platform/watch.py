"""The encoder-potentiometer watch of the CAN server (seed 7.5 layers 2 and 3, ch. 9).

Every cycle, for every actuated joint: the potentiometer angle (robot config calibration,
:class:`~aaubot.platform.config.PotCalibration`) minus the encoder angle of the joint's
first motor, averaged over the last ``window_cycles`` cycles (``[watch]``).

* **Layer 2 (new reason ``encoder_potentiometer``):** ``|mean| > band`` (the band of
  :meth:`~aaubot.platform.config.WatchSettings.band_deg`: the mean's noise + quantisation
  + the drift allowance + the residual gain error at that angle) -> the driver's safe
  state (every amplifier disabled), naming the joint.  A drifting potentiometer, a slipped
  encoder or a wrong homing all end here.
* **Layer 3 (the seed's potentiometer circuit):** the averaged potentiometer angle outside
  Table 5.3 widened by its noise (:meth:`WatchSettings.noise_deg`) -> emergency stop.

Runs only on a homed platform (the encoders are then joint angles).
"""

from __future__ import annotations

import math

import numpy as np

from aaubot.platform.config import ADC_MV_PER_STEP, RobotConfig
from aaubot.robot.description import default_description
from aaubot.robot.joints import ACTUATED
from aaubot.robot.wiring import motors_of_joint

__all__ = ["PotWatch", "WatchTrip"]


class WatchTrip:
    """What the watch found: ``layer`` 2 (disagreement) or 3 (range), the joint, text."""

    def __init__(self, layer: int, joint, detail: str):
        self.layer, self.joint, self.detail = layer, joint, detail

    def __repr__(self) -> str:
        return f"WatchTrip(layer {self.layer}: {self.detail})"


class PotWatch:
    """Sliding-mean comparison of potentiometer and encoder angles per joint."""

    def __init__(self, config: RobotConfig, units_of):
        w = config.watch
        self.n = w.window_cycles
        self.joints = ACTUATED
        self.first = np.array([motors_of_joint(j)[0].index for j in self.joints])
        pots = [config.pot(j) for j in self.joints]
        self.zero = np.array([p.zero_code for p in pots])
        self.dps = np.array([p.deg_per_step for p in pots])
        self.noise_deg = np.array([w.noise_deg(d) for d in self.dps])
        self.fixed_deg = self.noise_deg + w.drift_allowance_deg
        self.gain_allowance = w.gain_allowance
        desc = default_description()
        self.lower_deg = np.degrees([desc.joint(j).lower_rad for j in self.joints])
        self.upper_deg = np.degrees([desc.joint(j).upper_rad for j in self.joints])
        self.qc_per_deg = np.array([units_of(j).qc_per_rad for j in self.joints]) * math.pi / 180
        self._pot = np.zeros((self.n, len(self.joints)))
        self._enc = np.zeros((self.n, len(self.joints)))
        self.count = 0
        self.max_ratio = 0.0  # largest |mean| / band seen (for the report)

    def pot_deg(self, pot_mv: np.ndarray) -> np.ndarray:
        code = np.asarray(pot_mv, dtype=float)[self.first] / ADC_MV_PER_STEP
        return (code - self.zero) * self.dps

    def update(self, position_qc: np.ndarray, pot_mv: np.ndarray,
               fresh: np.ndarray | None = None) -> WatchTrip | None:
        """One cycle's readings (per motor); ``fresh``: per motor, whether this cycle's
        TxPDOs arrived.  A cycle in which a joint's first motor sent nothing is left out
        (its values are older ones, or the zeros before the first sample; a missing
        amplifier is the watchdog's business)."""
        if fresh is not None and not np.all(np.asarray(fresh, dtype=bool)[self.first]):
            return None
        k = self.count % self.n
        self._pot[k] = self.pot_deg(pot_mv)
        self._enc[k] = np.asarray(position_qc, dtype=float)[self.first] / self.qc_per_deg
        self.count += 1
        if self.count < self.n:
            return None
        pot = self._pot.mean(axis=0)
        enc = self._enc.mean(axis=0)
        d = pot - enc
        band = self.fixed_deg + self.gain_allowance * np.abs(enc)
        self.max_ratio = max(self.max_ratio, float(np.max(np.abs(d) / band)))
        out = (pot < self.lower_deg - self.noise_deg) | (pot > self.upper_deg + self.noise_deg)
        if out.any():
            i = int(np.flatnonzero(out)[0])
            j = self.joints[i]
            return WatchTrip(3, j, f"layer 3: joint {int(j)} ({j.joint_name}) potentiometer "
                             f"at {pot[i]:.2f} deg outside Table 5.3 [{self.lower_deg[i]:.1f}, "
                             f"{self.upper_deg[i]:.1f}] deg")
        bad = np.abs(d) > band
        if bad.any():
            i = int(np.argmax(np.abs(d) / band))
            j = self.joints[i]
            return WatchTrip(2, j, f"encoder-potentiometer watch: joint {int(j)} "
                             f"({j.joint_name}) potentiometer {pot[i]:.2f} deg, encoder "
                             f"{enc[i]:.2f} deg: {d[i]:+.2f} deg beyond the band "
                             f"{band[i]:.2f} deg")
        return None
