"""ZMP estimator from the two ankle force/torque sensors (seed 7.4.2, eq. 7.43-7.45).

Per foot (Fig. 7.19): the FTS at point ``s`` reports the wrench ``(F_s, M_s)`` the foot
exerts on the leg (moment about ``s``; :mod:`aaubot.sim.sensors`).  The foot below the
sensor is in equilibrium under that wrench's reaction, its own weight ``m_f g`` at its CoM
``c`` and the floor's wrench.  So the floor's force and moment about ``s`` are (world axes)::

    F_g = F_s - m_f g_vec
    M_g = M_s - (c - s) x m_f g_vec

and the floor's wrench acts at the centre of pressure ``p`` on the floor plane z = 0 with
a free moment about z only.  Writing ``M_g = (p - s) x F_g + tau_z e_z`` gives::

    p_x = s_x - (M_g,y + s_z F_g,x) / F_g,z
    p_y = s_y + (M_g,x - s_z F_g,y) / F_g,z

For a flat foot without horizontal force and foot weight this is ``p_x = s_x - M_y/F_z``,
``p_y = s_y + M_x/F_z``: the seed's eq. 7.43 ``l_x = M_x / F_z`` takes the moment about the
wrong axis and ignores the sensor height above the sole (deviation K5).  Eq. 7.44 is
``x_ZMP = P_FTS,x + l_x``.  Both feet (eq. 7.45)::

    p_ZMP = (F_z,L p_L + F_z,R p_R) / (F_z,L + F_z,R)

over the feet that carry at least ``min_force_n``.  Valid while the contact is on the floor
plane (flat foot or toe plate); on a flat floor the CoP of all contacts is the ZMP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aaubot.control.estimation import BodyState
from aaubot.robot.description import GRAVITY_M_S2
from aaubot.robotio.interface import SensorSnapshot

G_VEC = np.array([0.0, 0.0, -GRAVITY_M_S2])


@dataclass(frozen=True)
class ZmpEstimatorConfig:
    min_force_n: float = 20.0
    foot_mass_compensation: bool = True

    @classmethod
    def from_dict(cls, d: dict) -> ZmpEstimatorConfig:
        return cls(float(d["min_force_n"]), bool(d["foot_mass_compensation"]))


@dataclass(frozen=True)
class ZmpEstimate:
    """ZMP (robot frame, m) and the CoP of each foot (None when unloaded)."""

    zmp_m: np.ndarray | None  # (2,)
    cop_m: dict[str, np.ndarray | None]
    fz_n: dict[str, float]


def foot_cop(force_s: np.ndarray, moment_s: np.ndarray, s: np.ndarray, c: np.ndarray,
             foot_mass_kg: float) -> tuple[np.ndarray, float]:
    """CoP (x, y) on the floor z = 0 and the floor's normal force, from the FTS wrench in
    world axes at ``s`` (the module docstring's formula)."""
    fx, fy, fz = force_s.tolist()
    mx, my, _ = moment_s.tolist()
    sx, sy, sz = s.tolist()
    cx, cy, _ = c.tolist()
    wz = -foot_mass_kg * GRAVITY_M_S2  # the foot's weight, world z (N)
    fz -= wz  # F_g = F_s - m_f g_vec
    # M_g = M_s - (c - s) x (0, 0, wz),  (c - s) x (0, 0, wz) = ((c_y - s_y) wz, -(c_x - s_x) wz, 0)
    mx -= (cy - sy) * wz
    my += (cx - sx) * wz
    if fz == 0.0:
        return np.array([np.nan, np.nan]), 0.0
    return np.array([sx - (my + sz * fx) / fz, sy + (mx - sz * fy) / fz]), fz


class ZmpEstimator:
    """Stateless: one estimate per snapshot and body state."""

    def __init__(self, config: ZmpEstimatorConfig | None = None, foot_mass_kg: float = 2.76):
        self.config = config or ZmpEstimatorConfig()
        self.foot_mass_kg = float(foot_mass_kg) if self.config.foot_mass_compensation else 0.0

    def reset(self) -> None:  # stateless; kept for the controller protocol
        pass

    def update(self, snap: SensorSnapshot, body: BodyState) -> ZmpEstimate:
        cops: dict[str, np.ndarray | None] = {}
        fzs: dict[str, float] = {}
        num = np.zeros(2)
        den = 0.0
        for side, w in (("right", snap.fts_right), ("left", snap.fts_left)):
            foot = body.feet[side]
            R = foot.rotation
            cop, fz = foot_cop(R @ w.force_n, R @ w.moment_nm, foot.fts_position_m,
                               foot.com_position_m, self.foot_mass_kg)
            fzs[side] = fz
            if fz >= self.config.min_force_n:
                cops[side] = cop
                num += fz * cop
                den += fz
            else:
                cops[side] = None
        return ZmpEstimate(num / den if den > 0 else None, cops, fzs)


__all__ = ["G_VEC", "ZmpEstimate", "ZmpEstimator", "ZmpEstimatorConfig", "foot_cop"]
