"""DC motor, amplifier, friction and gearing model (seed 5.3, eq. 5.1-5.5, Tables 5.1-5.3).

The physical actuator of one joint: one or two Maxon DC motors (Table 5.2: joints 3, 4, 5,
10, 11, 12 have two, pulling one belt) driving the joint through the gear ratio G.

Motor side (seed 5.3.1, eq. 5.1-5.3)::

    i_M = (u - K_emf * omega_M) / (R_M + L_M s)           (5.1)  voltage mode
    J * domega_M/dt = tau_M - tau_F - tau_L                (5.2)
    tau_M = K_T * i_M                                      (5.3)

In current mode (the EPOS amplifier closes the current loop, Fig. 5.4) ``i_M`` is the
commanded current, clipped to the amplifier limit (deviation D7).  ``L_M`` defaults to 0,
as the seed sets it (5.3.1); give it to keep the electrical state.

Friction (seed eq. 5.4), three states: sliding (viscous + Coulomb), sticking (friction
cancels the net torque while it is within tau_c + tau_s) and breakaway (friction at its
stiction level tau_c + tau_s).  :func:`friction_torque_nm` is eq. 5.4 as written.

Time stepping (:meth:`MotorModel.step`) is backward Euler on the differential inclusion of
eq. 5.2 + 5.4: with p = J*omega + h*tau_net, the friction impulse is set-valued, so

* |p| <= h * tau_thr  ->  omega+ = 0 (sticks; friction = p / h, eq. 5.4 second line)
* otherwise           ->  omega+ = (p - sign(p) h tau_thr) / (J + h mu)

with tau_thr = tau_c while sliding and tau_c + tau_s while stuck (eq. 5.4 third line).
This sticks exactly, never chatters around omega = 0 and its steady sliding velocity under
constant torque is exactly (tau_net - tau_c) / mu, whatever the step.

Joint side (seed 5.3.4): theta = theta_M / G; the joint torque delivered is
G * sum_k (tau_M,k - tau_F,k - J_m domega_M/dt).  Dual-motor joints (seed 5.3.5, eq. 5.5):
a rigid, non-elastic belt makes both motors turn together; each carries half of the load,
tau_L,dual = tau_L / 2, and any mismatch of the two currents is carried by the belt as an
internal torque (reported, Fig. 5.6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np

from aaubot.errors import ConfigError
from aaubot.robot.description import (
    MOTOR_FRICTION_COULOMB_NM,
    MOTOR_FRICTION_VISCOUS_NMS,
    MOTORS,
    JointSpec,
    MotorSize,
)


def friction_torque_nm(omega_rad_s: float, tau_net_nm: float, coulomb_nm: float,
                       stiction_nm: float, viscous_nms_per_rad: float) -> float:
    """Friction torque tau_F of seed eq. 5.4 (motor side).

    ``tau_net_nm`` is tau_M - tau_L, the torque that drives the shaft before friction.

    * omega != 0: mu * omega + sign(omega) * tau_c
    * omega == 0 and |tau_net| <= tau_c + tau_s: tau_net (sticking, the shaft stays)
    * omega == 0 and |tau_net| >  tau_c + tau_s: sign(tau_net) (tau_c + tau_s) (breakaway)
    """
    if omega_rad_s != 0.0:
        return viscous_nms_per_rad * omega_rad_s + math.copysign(coulomb_nm, omega_rad_s)
    limit = coulomb_nm + stiction_nm
    if abs(tau_net_nm) <= limit:
        return tau_net_nm
    return math.copysign(limit, tau_net_nm)


class DriveMode(Enum):
    """What the amplifier is told: a current (EPOS current mode, Fig. 5.4) or a voltage
    (the full model of Fig. 5.3, eq. 5.1)."""

    CURRENT = "current"
    VOLTAGE = "voltage"


@dataclass(frozen=True)
class MotorParameters:
    """One DC motor with its friction, motor side, SI units.

    ``inertia_kg_m2`` is J of eq. 5.2: the rotor plus whatever load is rigidly attached
    (reflected to the motor shaft).  Defaults for friction: App. A.1 (deviation D9);
    stiction is not identified in the seed (5.3.7) and defaults to 0.
    """

    torque_constant_nm_per_a: float  # K_T = K_emf (5.3.1; Table 5.1)
    inertia_kg_m2: float  # J (eq. 5.2)
    resistance_ohm: float  # R_M (Table 5.1)
    inductance_h: float = 0.0  # L_M (5.3.1: set to 0 in the seed)
    viscous_nms_per_rad: float = MOTOR_FRICTION_VISCOUS_NMS  # mu (eq. 5.4, App. A.1)
    coulomb_nm: float = MOTOR_FRICTION_COULOMB_NM  # tau_c (eq. 5.4, App. A.1)
    stiction_nm: float = 0.0  # tau_s (eq. 5.4)
    max_current_a: float = math.inf  # amplifier limit (D7)

    def __post_init__(self) -> None:
        for name in ("torque_constant_nm_per_a", "inertia_kg_m2", "resistance_ohm",
                     "max_current_a"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"MotorParameters.{name} must be > 0, "
                                  f"got {getattr(self, name)!r}")
        for name in ("inductance_h", "viscous_nms_per_rad", "coulomb_nm", "stiction_nm"):
            value = getattr(self, name)
            if not (value >= 0 and math.isfinite(value)):
                raise ConfigError(f"MotorParameters.{name} must be finite and >= 0, "
                                  f"got {value!r}")

    @classmethod
    def from_table_5_1(cls, size: MotorSize | int, **overrides: float) -> MotorParameters:
        """K_T, J_m, R_m of Table 5.1, L_M of 5.3.1 (kept only if ``inductance_h`` is
        given), friction of App. A.1 (D9), current limit of D7."""
        spec = MOTORS[MotorSize(size)]
        base = cls(torque_constant_nm_per_a=spec.torque_constant_nm_per_a,
                   inertia_kg_m2=spec.rotor_inertia_kg_m2,
                   resistance_ohm=spec.terminal_resistance_ohm,
                   max_current_a=spec.max_current_a)
        return replace(base, **overrides)


@dataclass(frozen=True)
class MotorState:
    """Shaft angle (rad), rate (rad/s) and armature current (A), motor side.

    ``stuck`` is True while the shaft is held by static friction (omega exactly 0)."""

    angle_rad: float = 0.0
    velocity_rad_s: float = 0.0
    current_a: float = 0.0

    @property
    def stuck(self) -> bool:
        return self.velocity_rad_s == 0.0


@dataclass(frozen=True)
class StepResult:
    """What one time step produced (motor side unless named ``joint``)."""

    state: MotorState
    motor_torque_nm: float  # tau_M = K_T i (eq. 5.3), summed over the motors of a joint
    friction_torque_nm: float  # tau_F applied during the step (eq. 5.4), summed
    acceleration_rad_s2: float  # (omega+ - omega) / h
    current_saturated: bool  # the command exceeded the amplifier limit (D7)


def stick_slip_velocity(omega_rad_s: float, tau_net_nm: float, dt_s: float,
                        inertia_kg_m2: float, viscous: float, coulomb: float,
                        stiction: float) -> tuple[float, float]:
    """Backward-Euler step of J domega/dt = tau_net - tau_F(omega) (eq. 5.2, 5.4).

    Returns (omega+, tau_F).  See the module docstring for the set-valued friction step."""
    threshold = coulomb + (stiction if omega_rad_s == 0.0 else 0.0)
    p = inertia_kg_m2 * omega_rad_s + dt_s * tau_net_nm
    if abs(p) <= dt_s * threshold:
        return 0.0, p / dt_s
    w = (p - math.copysign(dt_s * threshold, p)) / (inertia_kg_m2 + dt_s * viscous)
    return w, viscous * w + math.copysign(threshold, p)


@dataclass(frozen=True)
class MotorModel:
    """A single DC motor + amplifier (seed Fig. 5.3 / 5.4), motor side, pure stepping.

    ``step`` never mutates: it returns the next state.  ``load_torque_nm`` is tau_L of
    eq. 5.2 (motor side)."""

    params: MotorParameters
    mode: DriveMode = DriveMode.CURRENT

    def current_from_command(self, command: float, state: MotorState,
                             dt_s: float) -> tuple[float, bool]:
        """Armature current for a command: eq. 5.1 in voltage mode, the command itself in
        current mode (Fig. 5.4); clipped to the amplifier limit."""
        p = self.params
        if self.mode is DriveMode.CURRENT:
            i = float(command)
        elif p.inductance_h == 0.0:
            i = (command - p.torque_constant_nm_per_a * state.velocity_rad_s) / p.resistance_ohm
        else:  # backward Euler on L di/dt = u - R i - K_emf omega
            L = p.inductance_h
            emf = p.torque_constant_nm_per_a * state.velocity_rad_s
            i = (L * state.current_a + dt_s * (command - emf)) / (L + dt_s * p.resistance_ohm)
        saturated = abs(i) > p.max_current_a
        return float(np.clip(i, -p.max_current_a, p.max_current_a)), saturated

    def step(self, state: MotorState, command: float, dt_s: float,
             load_torque_nm: float = 0.0) -> StepResult:
        """Advance by ``dt_s`` under a current (A) or voltage (V) command (ZOH)."""
        if not dt_s > 0:
            raise ConfigError(f"time step must be > 0 s, got {dt_s!r}")
        p = self.params
        i, sat = self.current_from_command(command, state, dt_s)
        tau_m = p.torque_constant_nm_per_a * i
        w, tau_f = stick_slip_velocity(state.velocity_rad_s, tau_m - load_torque_nm, dt_s,
                                       p.inertia_kg_m2, p.viscous_nms_per_rad, p.coulomb_nm,
                                       p.stiction_nm)
        new = MotorState(state.angle_rad + dt_s * w, w, i)
        return StepResult(new, tau_m, tau_f, (w - state.velocity_rad_s) / dt_s, sat)

    def steady_velocity_rad_s(self, current_a: float, load_torque_nm: float = 0.0) -> float:
        """Sliding steady state of eq. 5.2/5.4 under a constant current:
        omega = (K_T i - tau_L - sign * tau_c) / mu, or 0 if friction holds."""
        p = self.params
        net = p.torque_constant_nm_per_a * current_a - load_torque_nm
        if abs(net) <= p.coulomb_nm:
            return 0.0
        if p.viscous_nms_per_rad == 0:
            return math.copysign(math.inf, net)
        return (net - math.copysign(p.coulomb_nm, net)) / p.viscous_nms_per_rad


@dataclass(frozen=True)
class JointActuatorState:
    """Joint angle (rad) and rate (rad/s), seed sign, and the motor currents (A)."""

    angle_rad: float = 0.0
    velocity_rad_s: float = 0.0
    currents_a: tuple[float, ...] = (0.0,)


@dataclass(frozen=True)
class JointActuatorStep:
    state: JointActuatorState
    joint_torque_nm: float  # delivered to the link: G * sum(tau_M - tau_F) - G n J_m domega_M
    motor_torques_nm: tuple[float, ...]  # K_T i_k (eq. 5.3)
    motor_load_torques_nm: tuple[float, ...]  # tau_L per motor (eq. 5.5: tau_L / 2 each)
    belt_internal_torque_nm: float  # (tau_1 - tau_2) / 2 motor side, 0 for single motors
    friction_torque_nm: float  # total, motor side
    current_saturated: bool
    velocity_limit_exceeded: bool  # |omega| > Table 5.2 max link velocity
    at_range_limit: bool  # clamped at a Table 5.3 limit (only with hard stops)


@dataclass(frozen=True)
class ActuationLimits:
    """Actuation limits of one joint (seed 5.3.6): Table 5.3 range, Table 5.2 velocity,
    the amplifier current limit (D7)."""

    lower_rad: float = -math.inf
    upper_rad: float = math.inf
    max_velocity_rad_s: float = math.inf
    max_current_a: float = math.inf


@dataclass(frozen=True)
class GearedJointActuator:
    """One joint's actuation: n identical motors (1, or 2 on one belt) through gear G.

    Current mode (Fig. 5.4 / 5.6): inputs are the n motor currents.  The joint's own link
    inertia is *not* included (that is the rigid-body model's job); ``load_inertia_kg_m2``
    adds a rigid load on the joint side when the actuator is used alone (as on the arm test
    bench of App. A.1).  ``hard_stops`` clamps the angle at the Table 5.3 range.
    """

    motor: MotorParameters
    gear_ratio: float
    n_motors: int = 1
    load_inertia_kg_m2: float = 0.0
    limits: ActuationLimits = field(default_factory=ActuationLimits)
    hard_stops: bool = False

    def __post_init__(self) -> None:
        if self.n_motors not in (1, 2):
            raise ConfigError(f"a joint has 1 or 2 motors (Table 5.2), got {self.n_motors}")
        if not self.gear_ratio > 0:
            raise ConfigError(f"gear ratio must be > 0, got {self.gear_ratio!r}")

    @classmethod
    def for_joint(cls, spec: JointSpec, **kw) -> GearedJointActuator:
        """The actuator of an actuated seed joint: motor of Table 5.2 with the constants of
        Table 5.1, its gear ratio, dual motors per Table 5.2, limits of Tables 5.2/5.3."""
        if not spec.actuated:
            raise ConfigError(f"joint {spec.number} ({spec.name}) is passive: it has no motor")
        motor = MotorParameters.from_table_5_1(spec.motor)
        limits = ActuationLimits(spec.lower_rad, spec.upper_rad,
                                 spec.max_velocity_rad_s or math.inf, motor.max_current_a)
        return cls(motor, float(spec.gear_ratio), spec.n_motors, limits=limits, **kw)

    # --- joint-space constants (seed 5.3.4) -------------------------------------------
    @property
    def reflected_inertia_kg_m2(self) -> float:
        """n J_m G^2: rotor inertia seen at the joint (armature)."""
        return self.n_motors * self.motor.inertia_kg_m2 * self.gear_ratio**2

    @property
    def joint_viscous_nms_per_rad(self) -> float:
        """n mu G^2 (eq. 5.26 diag entry)."""
        return self.n_motors * self.motor.viscous_nms_per_rad * self.gear_ratio**2

    @property
    def joint_coulomb_nm(self) -> float:
        return self.n_motors * self.motor.coulomb_nm * self.gear_ratio

    def torque_per_ampere_nm(self) -> float:
        """Joint torque per ampere in each motor: G K_T (Fig. 5.4)."""
        return self.gear_ratio * self.motor.torque_constant_nm_per_a

    def ideal_joint_torque_nm(self, currents_a) -> float:
        """Current-mode reduction (Fig. 5.4/5.6): G K_T sum_k i_k, clipped at the current
        limit, friction and rotor inertia not included."""
        i = np.clip(np.atleast_1d(np.asarray(currents_a, float)), -self.motor.max_current_a,
                    self.motor.max_current_a)
        self._check_currents(i)
        return float(self.torque_per_ampere_nm() * i.sum())

    def _check_currents(self, i: np.ndarray) -> None:
        if i.shape != (self.n_motors,):
            raise ConfigError(f"expected {self.n_motors} motor current(s), got {i.shape[0]}")

    def step(self, state: JointActuatorState, currents_a, dt_s: float,
             load_torque_joint_nm: float = 0.0) -> JointActuatorStep:
        """Advance by ``dt_s`` with the motor currents held (ZOH).

        ``load_torque_joint_nm`` is the torque the link exerts back on the joint (tau_L at
        the joint); each motor sees tau_L / (n G) (eq. 5.5 for n = 2)."""
        if not dt_s > 0:
            raise ConfigError(f"time step must be > 0 s, got {dt_s!r}")
        m, G, n = self.motor, self.gear_ratio, self.n_motors
        raw = np.atleast_1d(np.asarray(currents_a, float))
        self._check_currents(raw)
        i = np.clip(raw, -m.max_current_a, m.max_current_a)
        sat = bool(np.any(np.abs(raw) > m.max_current_a))
        tau_k = m.torque_constant_nm_per_a * i
        tau_load_motor = load_torque_joint_nm / G  # total, motor side
        J_eq = n * m.inertia_kg_m2 + self.load_inertia_kg_m2 / G**2
        omega = state.velocity_rad_s * G
        w, tau_f = stick_slip_velocity(omega, float(tau_k.sum()) - tau_load_motor, dt_s, J_eq,
                                       n * m.viscous_nms_per_rad, n * m.coulomb_nm,
                                       n * m.stiction_nm)
        dw = (w - omega) / dt_s
        angle = state.angle_rad + dt_s * w / G
        vel = w / G
        at_limit = False
        if self.hard_stops and not self.limits.lower_rad <= angle <= self.limits.upper_rad:
            angle = float(np.clip(angle, self.limits.lower_rad, self.limits.upper_rad))
            vel, at_limit = 0.0, True
        per_motor_load = tau_load_motor / n  # eq. 5.5
        belt = float(tau_k[0] - tau_k[1]) / 2 if n == 2 else 0.0
        # Torque delivered to the link by the gear: motors' torque less friction and the
        # torque spent accelerating the rotors.
        joint_tau = G * (float(tau_k.sum()) - tau_f - n * m.inertia_kg_m2 * dw)
        new = JointActuatorState(angle, vel, tuple(float(x) for x in i))
        return JointActuatorStep(new, joint_tau, tuple(float(x) for x in tau_k),
                                 (per_motor_load,) * n, belt, tau_f, sat,
                                 abs(vel) > self.limits.max_velocity_rad_s, at_limit)


__all__ = ["ActuationLimits", "DriveMode", "GearedJointActuator", "JointActuatorState",
           "JointActuatorStep", "MotorModel", "MotorParameters", "MotorState", "StepResult",
           "friction_torque_nm", "stick_slip_velocity"]
