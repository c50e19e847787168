"""Foot contact model (seed App. D, eq. D.1-D.16): the ground's force and moment on a foot.

A spring-damper between the foot and its touchdown reference (D.2), active only in the
support phases where the foot touches the ground (D.9-D.12), then limited by the
constraints of D.3: no pulling (F_z >= 0, D.13), the centre of pressure inside the contact
area (moment limits D.14-D.15) and Coulomb friction (D.16, mu = 0.5)::

    k_t = m_tot g / L_max                        (D.1)   c_t = 7000 N s/m          (D.2)
    k_r = 5000 N m/rad                           (D.3)   c_r = 35000 N m s/rad     (D.4)
    k_t_vec = k_t [0.5 0.2 1.0]                  (D.5)
    c_t_vec = c_t [0.5 0.2 1.0] dL_f / L_max     (D.6)   (damping grows with penetration)
    k_r_vec = k_r [1.0 1.0 0.5]                  (D.7)
    c_r_vec = c_r [1.0 1.0 0.5] dL_f / L_max     (D.8)
    F = k_t_vec * dL - c_t_vec * dP/dt,   M = k_r_vec * dTheta - c_r_vec * omega   (D.9-D.12)

Conventions (the seed's figures are lost; deviation Y5):

* Reference point: the foot's sole frame (``right_sole``/``left_sole``: the toe joint axis
  in the sole plane, seed 2.1), not the foot CoM; :meth:`ContactWrench.moment_about` moves
  the moment to any point (e.g. the CoM the seed applies it at).
* dL = p_ref - p: the translational spring deflection from the touchdown reference
  position of the reference point, world axes; dL_f = dL_z is the penetration.
  dTheta = -(roll, pitch, yaw) of the foot relative to its reference orientation (0, D.2).
* The CoP region is the part of the foot touching the ground, in the foot's heading frame
  (x forward): flat foot (heel to toe tip), toe only (the toe plate) or heel only; with
  M_y = -x_cop F_z and M_x = y_cop F_z about the reference point, D.14-D.15 read
  -d_front F_z <= M_y <= d_back F_z  (seed: -d2 F_z <= M_y <= d1 F_z) and |M_x| <= d3 F_z.
* Which foot touches in which phase: the physical reading of the phase names (eq. 5.35);
  the seed's literal sets D.9-D.12 (which, e.g., give the right foot a moment in SSP-L-T)
  are available as ``contact_sets="seed"``.
* "All traction forces are ignored if the foot moves upwards" (after D.16) is kept,
  switchable.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from aaubot.dynamics.phases import SupportPhase
from aaubot.errors import ConfigError
from aaubot.robot.description import GRAVITY_M_S2, RobotDescription, default_description

P = SupportPhase


class FootRegion(Enum):
    """Which part of the sole carries the load."""

    NONE = "none"
    FLAT = "flat"  # heel to toe tip
    TOE = "toe"  # toe plate only (the foot pivots about the toe)
    HEEL = "heel"  # heel edge only (heel strike of the front foot)


def contact_region(phase: SupportPhase, side: str) -> FootRegion:
    """Physical contact region of foot ``side`` in ``phase`` (eq. 5.35, seed 2.2).

    The letter of a phase names the support foot (SSP) or the rear foot (DSP); in DSP-X-T
    the rear foot stands on its toe and the front foot is flat, in DSP-X-TH the rear foot
    stands on its toe and the front foot's heel strikes (seed 2.2, Fig. 2.5)."""
    if side not in ("right", "left"):
        raise ConfigError(f"side must be 'right' or 'left', not {side!r}")
    phase = SupportPhase.parse(phase)
    named = phase.side == side
    if not phase.is_double_support:
        if not named:
            return FootRegion.NONE
        return FootRegion.TOE if phase.toe_only else FootRegion.FLAT
    if named:  # the rear foot
        return FootRegion.TOE if phase.name.endswith(("_T", "_TH")) else FootRegion.FLAT
    return FootRegion.HEEL if phase.name.endswith("_TH") else FootRegion.FLAT


# Seed eq. D.9-D.12, literally: phases in which the force / moment acts on each foot.
SEED_FORCE_PHASES = {"left": {P.SSP_L, P.DSP_L, P.DSP_R, P.DSP_R_T, P.DSP_R_TH},
                     "right": {P.SSP_R, P.DSP_L, P.DSP_R, P.DSP_L_T, P.DSP_L_TH}}
SEED_MOMENT_PHASES = {"left": {P.SSP_L, P.SSP_L_T, P.DSP_L, P.DSP_L_T, P.DSP_L_TH},
                      "right": {P.SSP_R, P.SSP_L_T, P.DSP_L, P.DSP_R_T, P.DSP_R_TH}}


@dataclass(frozen=True)
class FootContactParameters:
    """Coefficients of App. D (SI).  Defaults: D.1-D.8 and D.16; the foot geometry for the
    CoP limits from the robot description (deviation D5)."""

    total_mass_kg: float = 68.47  # m_Tot (D.1)
    gravity_m_s2: float = GRAVITY_M_S2  # D.1 uses 9.82 (D11)
    max_penetration_m: float = 0.001  # L_max (D.1)
    translational_damping_ns_per_m: float = 7000.0  # c_t (D.2)
    rotational_stiffness_nm_per_rad: float = 5000.0  # k_r (D.3)
    rotational_damping_nms_per_rad: float = 35000.0  # c_r (D.4)
    translational_weights: tuple[float, float, float] = (0.5, 0.2, 1.0)  # D.5, D.6
    rotational_weights: tuple[float, float, float] = (1.0, 1.0, 0.5)  # D.7, D.8
    friction_mu: float = 0.5  # D.16
    heel_x_m: float = -0.245  # sole rear edge relative to the toe joint (description, D5)
    toe_tip_x_m: float = 0.060  # toe plate front edge relative to the toe joint (D5)
    heel_length_m: float = 0.03  # length of the heel edge that carries a heel strike (Y5)
    half_width_m: float = 0.0555  # d3 (D.15): half the sole width (D5)
    drop_traction_when_lifting: bool = True  # App. D.3, last paragraph
    contact_sets: str = "physical"  # or "seed" (D.9-D.12 literally)

    def __post_init__(self) -> None:
        for name in ("total_mass_kg", "gravity_m_s2", "max_penetration_m", "friction_mu",
                     "half_width_m", "toe_tip_x_m", "heel_length_m"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"FootContactParameters.{name} must be > 0")
        if not self.heel_x_m < 0:
            raise ConfigError("FootContactParameters.heel_x_m must be < 0 (behind the toe)")
        if self.contact_sets not in ("physical", "seed"):
            raise ConfigError(f"contact_sets must be 'physical' or 'seed', not "
                              f"{self.contact_sets!r}")

    @classmethod
    def from_description(cls, desc: RobotDescription | None = None, **kw) -> FootContactParameters:
        desc = desc or default_description()
        f = desc.foot
        base = dict(total_mass_kg=desc.total_mass_kg,
                    heel_x_m=f.heel_x_m - f.toe_joint_m[0], toe_tip_x_m=f.toe_length_m,
                    half_width_m=f.sole_width_m / 2)
        base.update(kw)
        return cls(**base)

    @property
    def translational_stiffness_n_per_m(self) -> float:
        """k_t = m_Tot g / L_max (D.1)."""
        return self.total_mass_kg * self.gravity_m_s2 / self.max_penetration_m

    def cop_x_range_m(self, region: FootRegion) -> tuple[float, float]:
        """x extent of the loaded region, foot heading frame, relative to the toe joint."""
        if region is FootRegion.FLAT:
            return self.heel_x_m, self.toe_tip_x_m
        if region is FootRegion.TOE:
            return 0.0, self.toe_tip_x_m
        if region is FootRegion.HEEL:
            return self.heel_x_m, self.heel_x_m + self.heel_length_m
        raise ConfigError("no contact region")


@dataclass(frozen=True)
class FootState:
    """State of one foot's reference point (sole frame), world axes, SI.

    ``reference_position_m``: where the reference point was recorded at touchdown (D.2).
    ``rpy_rad``: foot roll, pitch, yaw relative to the reference orientation (0, D.2)."""

    position_m: np.ndarray
    velocity_m_s: np.ndarray
    rpy_rad: np.ndarray
    angular_velocity_rad_s: np.ndarray
    reference_position_m: np.ndarray

    @classmethod
    def make(cls, position_m, velocity_m_s=(0, 0, 0), rpy_rad=(0, 0, 0),
             angular_velocity_rad_s=(0, 0, 0), reference_position_m=None) -> FootState:
        p = np.asarray(position_m, float)
        ref = np.array([p[0], p[1], 0.0]) if reference_position_m is None else \
            np.asarray(reference_position_m, float)
        return cls(p, np.asarray(velocity_m_s, float), np.asarray(rpy_rad, float),
                   np.asarray(angular_velocity_rad_s, float), ref)


@dataclass(frozen=True)
class ContactWrench:
    """The ground's force (N) and moment (N m, about the reference point) on the foot, world
    axes, and what the constraints did."""

    force_n: np.ndarray
    moment_nm: np.ndarray
    reference_point_m: np.ndarray
    region: FootRegion
    cop_m: np.ndarray | None  # centre of pressure (world, on the ground plane), None if F_z=0
    unilateral_clipped: bool  # D.13 removed a pulling force
    cop_clipped: bool  # D.14-D.15 limited M_x / M_y
    friction_clipped: bool  # D.16 scaled the traction
    raw_force_n: np.ndarray  # spring-damper force before the constraints
    raw_moment_nm: np.ndarray

    @property
    def in_contact(self) -> bool:
        return bool(self.force_n[2] > 0)

    def moment_about(self, point_m) -> np.ndarray:
        """Moment about another point: M_P = M_ref + (ref - P) x F."""
        return self.moment_nm + np.cross(self.reference_point_m - np.asarray(point_m, float),
                                         self.force_n)


def _zero(state: FootState, region: FootRegion, raw_f=None, raw_m=None,
          unilateral: bool = False) -> ContactWrench:
    z = np.zeros(3)
    return ContactWrench(z, z.copy(), state.position_m, region, None, unilateral, False, False,
                         z.copy() if raw_f is None else raw_f, z.copy() if raw_m is None else raw_m)


def foot_wrench(state: FootState, phase: SupportPhase | str, side: str,
                params: FootContactParameters | None = None) -> ContactWrench:
    """The ground's wrench on foot ``side`` in ``phase`` (seed App. D, eq. D.1-D.16)."""
    prm = params or FootContactParameters()
    phase = SupportPhase.parse(phase)
    region = contact_region(phase, side)
    if prm.contact_sets == "seed":
        force_on = phase in SEED_FORCE_PHASES[side]
        moment_on = phase in SEED_MOMENT_PHASES[side]
        if region is FootRegion.NONE and (force_on or moment_on):
            region = FootRegion.FLAT
    else:
        force_on = moment_on = region is not FootRegion.NONE
    if not (force_on or moment_on):
        return _zero(state, FootRegion.NONE)
    dL = state.reference_position_m - state.position_m  # deflection (D.2)
    pen = float(dL[2])  # dL_f
    if pen <= 0:  # above the ground: the springs are not compressed, nothing touches
        return _zero(state, region)
    Lmax = prm.max_penetration_m
    wt = np.asarray(prm.translational_weights, float)
    wr = np.asarray(prm.rotational_weights, float)
    k_t = prm.translational_stiffness_n_per_m * wt  # D.5
    c_t = prm.translational_damping_ns_per_m * wt * pen / Lmax  # D.6
    k_r = prm.rotational_stiffness_nm_per_rad * wr  # D.7
    c_r = prm.rotational_damping_nms_per_rad * wr * pen / Lmax  # D.8
    F = (k_t * dL - c_t * state.velocity_m_s) if force_on else np.zeros(3)  # D.9/D.10
    M = (k_r * (-state.rpy_rad) - c_r * state.angular_velocity_rad_s) if moment_on \
        else np.zeros(3)  # D.11/D.12
    raw_f, raw_m = F.copy(), M.copy()
    if F[2] <= 0:  # D.13: the floor cannot pull
        return _zero(state, region, raw_f, raw_m, unilateral=True)
    if prm.drop_traction_when_lifting and state.velocity_m_s[2] > 0:
        F[:2] = 0.0
    # D.16: friction cone, scale the traction down
    fric_clip = False
    ft = float(np.hypot(F[0], F[1]))
    if ft > prm.friction_mu * F[2]:
        F[:2] *= prm.friction_mu * F[2] / ft
        fric_clip = True
    # D.14-D.15 in the foot heading frame (yaw), M_y = -x_cop F_z, M_x = y_cop F_z
    yaw = float(state.rpy_rad[2])
    c, s = np.cos(yaw), np.sin(yaw)
    mx_h = c * M[0] + s * M[1]
    my_h = -s * M[0] + c * M[1]
    x0, x1 = prm.cop_x_range_m(region)
    d3 = prm.half_width_m
    my_c = float(np.clip(my_h, -x1 * F[2], -x0 * F[2]))
    mx_c = float(np.clip(mx_h, -d3 * F[2], d3 * F[2]))
    cop_clip = (my_c != my_h) or (mx_c != mx_h)
    M = np.array([c * mx_c - s * my_c, s * mx_c + c * my_c, M[2]])
    # CoP on the ground plane below the reference point (small-tilt approximation)
    x_h, y_h = -my_c / F[2], mx_c / F[2]
    cop = np.array([state.position_m[0] + c * x_h - s * y_h,
                    state.position_m[1] + s * x_h + c * y_h, 0.0])
    return ContactWrench(F, M, state.position_m.copy(), region, cop, False, cop_clip, fric_clip,
                         raw_f, raw_m)


__all__ = ["SEED_FORCE_PHASES", "SEED_MOMENT_PHASES", "ContactWrench", "FootContactParameters",
           "FootRegion", "FootState", "contact_region", "foot_wrench"]
