"""ZMP controller: the slow PI outer loop of seed Fig. 7.17 around the torso controller.

The error between the ZMP reference and the estimated ZMP, turned into the torso's
heading frame (``R_z(-yaw)``, the frame in which the waist joints lean the torso), gives
a desired shift of the GCoM (m)::

    d = P e + I integral(e) dt,     e = R_z(-yaw) (zmp_ref - zmp_est)     (P = 1, I = 2 1/s)

In static gait the ZMP is the GCoM (seed 7.3.3), and leaning the torso by ``Delta theta``
moves the GCoM by eq. 7.38-7.39::

    Delta x = sin(Delta theta_17) |b_t| m_t / M,      Delta y = -sin(Delta theta_16) |b_t| m_t / M

(joint 17 = pitch about y moves the torso's CoM along +x, joint 16 = roll about x along -y;
7.3.3 swaps the two names and so eq. 7.40-7.41 put the roll range on x; K4).  The shift is
limited to what the joints can still lean from their planned angle within Table 5.3 (less
``joint_margin_deg``): the bounds of eq. 7.39-7.41, 0.087 m forward and 0.0018 m back in x,
0.024 m / 0.020 m in y for the upright torso.  The integrator stops while the output sits
on a bound (anti-windup).  The output is the pair of torso angle offsets (rad).

The error is low-passed first (time constant ``filter_time_constant_s``): the ZMP of the
FTS carries every tick's dynamics, and leaning the torso *fast* moves the ZMP the other way
(the reaction of its angular acceleration, seed 8.2), so the loop must act only on the
slow part of the error (deviation K4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aaubot.robot.description import RobotDescription, default_description
from aaubot.robot.joints import Joint


@dataclass(frozen=True)
class ZmpPIConfig:
    p_gain: float = 1.0
    i_gain_per_s: float = 2.0
    torso_mass_kg: float = 21.6
    torso_com_distance_m: float = 0.3415
    total_mass_kg: float = 68.46
    joint_margin_rad: float = np.radians(1.0)
    filter_time_constant_s: float = 0.5

    @classmethod
    def from_dict(cls, zmp: dict, torso: dict, desc: RobotDescription | None = None
                  ) -> ZmpPIConfig:
        desc = desc or default_description()
        total = zmp["total_mass_kg"]
        return cls(float(zmp["p_gain"]), float(zmp["i_gain_per_s"]), float(torso["mass_kg"]),
                   float(np.linalg.norm(np.asarray(torso["com_offset_m"], dtype=float))),
                   desc.total_mass_kg if total == "description" else float(total),
                   np.radians(float(zmp["joint_margin_deg"])),
                   float(zmp["filter_time_constant_s"]))


class ZmpPIController:
    """State: the integral of the error (m s, torso heading frame)."""

    def __init__(self, config: ZmpPIConfig | None = None, period_s: float = 0.004,
                 desc: RobotDescription | None = None):
        self.config = config or ZmpPIConfig()
        self.period_s = float(period_s)
        desc = desc or default_description()
        tau = self.config.filter_time_constant_s
        self._alpha = self.period_s / (tau + self.period_s)
        self.lever_m = self.config.torso_com_distance_m * self.config.torso_mass_kg \
            / self.config.total_mass_kg  # |b_t| m_t / M  (eq. 7.39)
        m = self.config.joint_margin_rad
        j16, j17 = desc.joint(Joint.WAIST_ROLL), desc.joint(Joint.WAIST_PITCH)
        self.roll_range = (j16.lower_rad + m, j16.upper_rad - m)
        self.pitch_range = (j17.lower_rad + m, j17.upper_rad - m)
        self.reset()

    def reset(self) -> None:
        self.integral_m_s = np.zeros(2)
        self.shift_m = np.zeros(2)
        self.error_m: list[float] | None = None  # low-passed error (torso heading frame)

    def bounds(self, roll_plan_rad: float, pitch_plan_rad: float
               ) -> tuple[tuple[float, float], tuple[float, float]]:
        """((x_low, x_high), (y_low, y_high)) GCoM shift reachable from the planned angles."""
        half = math.pi / 2
        lo_p = max(-half, min(half, self.pitch_range[0] - pitch_plan_rad))
        hi_p = max(-half, min(half, self.pitch_range[1] - pitch_plan_rad))
        lo_r = max(-half, min(half, self.roll_range[0] - roll_plan_rad))
        hi_r = max(-half, min(half, self.roll_range[1] - roll_plan_rad))
        k = self.lever_m
        return ((k * math.sin(min(lo_p, 0.0)), k * math.sin(max(hi_p, 0.0))),
                (-k * math.sin(max(hi_r, 0.0)), -k * math.sin(min(lo_r, 0.0))))

    def update(self, zmp_ref_m: np.ndarray, zmp_est_m: np.ndarray | None, torso_yaw_rad: float,
               roll_plan_rad: float, pitch_plan_rad: float, gain: float = 1.0
               ) -> tuple[float, float]:
        """-> (Delta theta_16, Delta theta_17) in rad.  Without an estimate (no foot loaded)
        the integrator holds and the last output stays.  ``gain`` in [0, 1] scales the
        output (engagement ramp at the start)."""
        cfg = self.config
        bx, by = self.bounds(roll_plan_rad, pitch_plan_rad)
        if zmp_est_m is not None:
            c, s = math.cos(torso_yaw_rad), math.sin(torso_yaw_rad)
            rx, ry = zmp_ref_m.tolist()
            ex_, ey_ = zmp_est_m.tolist()
            dx, dy = rx - ex_, ry - ey_
            raw = (c * dx + s * dy, -s * dx + c * dy)
            if self.error_m is None:
                self.error_m = list(raw)
            a = self._alpha
            self.error_m = [self.error_m[i] + a * (raw[i] - self.error_m[i]) for i in (0, 1)]
            e = self.error_m
            out = []
            for i, (lo, hi) in enumerate((bx, by)):
                integ = self.integral_m_s[i] + e[i] * self.period_s
                d = cfg.p_gain * e[i] + cfg.i_gain_per_s * integ
                # anti-windup: integrate while inside the bounds or when the error drives
                # the output back in
                if lo < d < hi or (d >= hi and e[i] < 0) or (d <= lo and e[i] > 0):
                    self.integral_m_s[i] = integ
                d = cfg.p_gain * e[i] + cfg.i_gain_per_s * self.integral_m_s[i]
                out.append(max(lo, min(hi, gain * d)))
            self.shift_m[:] = out
        else:
            self.shift_m[0] = max(bx[0], min(bx[1], self.shift_m[0]))
            self.shift_m[1] = max(by[0], min(by[1], self.shift_m[1]))
        k = self.lever_m
        d_pitch = math.asin(max(-1.0, min(1.0, self.shift_m[0] / k)))
        d_roll = -math.asin(max(-1.0, min(1.0, self.shift_m[1] / k)))
        return d_roll, d_pitch


__all__ = ["ZmpPIConfig", "ZmpPIController"]
