"""DC motor + friction + gearing model (seed 5.3, eq. 5.1-5.5) against hand-computed cases."""

import math

import numpy as np
import pytest

from aaubot.dynamics.motor import (
    DriveMode,
    GearedJointActuator,
    JointActuatorState,
    MotorModel,
    MotorParameters,
    MotorState,
    friction_torque_nm,
)
from aaubot.errors import ConfigError
from aaubot.robot.description import default_description
from aaubot.robot.joints import Joint

# App. A.1 numbers: the left arm's motor (60 W, Table 5.1) with the seed's estimates.
KT = 53.8e-3
J = 12.15e-6
TAU_C = 48.76e-3
MU = 52.42e-6
TAU_S = 10e-3  # stiction is not identified in the seed; a hand-picked test value


def arm_motor(**kw) -> MotorModel:
    p = dict(torque_constant_nm_per_a=KT, inertia_kg_m2=J, resistance_ohm=2.52,
             viscous_nms_per_rad=MU, coulomb_nm=TAU_C, stiction_nm=TAU_S)
    p.update(kw)
    return MotorModel(MotorParameters(**p))


def test_friction_eq_5_4_three_branches():
    # sliding: mu * omega + sign(omega) tau_c
    assert friction_torque_nm(100.0, 0.0, TAU_C, TAU_S, MU) == pytest.approx(MU * 100 + TAU_C,
                                                                             rel=1e-15)
    assert friction_torque_nm(-100.0, 0.0, TAU_C, TAU_S, MU) == pytest.approx(-MU * 100 - TAU_C,
                                                                              rel=1e-15)
    # sticking: cancels the net torque up to tau_c + tau_s (inclusive)
    assert friction_torque_nm(0.0, 0.05, TAU_C, TAU_S, MU) == 0.05
    assert friction_torque_nm(0.0, -(TAU_C + TAU_S), TAU_C, TAU_S, MU) == -(TAU_C + TAU_S)
    # breakaway: saturated at tau_c + tau_s
    assert friction_torque_nm(0.0, 1.0, TAU_C, TAU_S, MU) == TAU_C + TAU_S
    assert friction_torque_nm(0.0, -1.0, TAU_C, TAU_S, MU) == -(TAU_C + TAU_S)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_breakaway_exactly_at_tau_c_plus_tau_s(sign):
    m = arm_motor()
    i_break = (TAU_C + TAU_S) / KT
    s = MotorState()
    # exactly at the breakaway torque the shaft stays (eq. 5.4 uses <=) ...
    for _ in range(100):
        s = m.step(s, sign * i_break, 1e-3).state
    assert s.velocity_rad_s == 0.0 and s.angle_rad == 0.0
    # ... and a hair above it, it moves in the direction of the torque.
    r = m.step(MotorState(), sign * i_break * (1 + 1e-9), 1e-3)
    assert np.sign(r.state.velocity_rad_s) == sign
    assert r.friction_torque_nm == pytest.approx(sign * (TAU_C + TAU_S), rel=1e-12)


def test_sticks_between_coulomb_and_stiction_and_slides_on_once_moving():
    m = arm_motor()
    i = (TAU_C + 0.5 * TAU_S) / KT  # above tau_c, below tau_c + tau_s
    s = MotorState()
    for _ in range(1000):
        s = m.step(s, i, 1e-3).state
    assert s.velocity_rad_s == 0.0  # stiction holds it
    # the same torque keeps a moving shaft moving: steady speed 0.5 tau_s / mu
    s = MotorState(velocity_rad_s=50.0)
    for _ in range(5000):
        s = m.step(s, i, 1e-3).state
    # 5 s = 21 time constants J/mu; the backward-Euler fixed point is exact, so only the
    # decay exp(-5 mu / J) ~ 1e-9 remains
    assert s.velocity_rad_s == pytest.approx(0.5 * TAU_S / MU, rel=1e-6)


@pytest.mark.parametrize("current_a,load_nm", [(1.2, 0.0), (1.5, 0.02), (-2.0, 0.01)])
def test_steady_velocity_under_constant_current(current_a, load_nm):
    m = arm_motor()
    net = KT * current_a - load_nm
    expected = (net - math.copysign(TAU_C, net)) / MU  # hand-computed eq. 5.2 + 5.4
    assert m.steady_velocity_rad_s(current_a, load_nm) == pytest.approx(expected, rel=1e-14)
    s = MotorState()
    for _ in range(3000):  # 3 s = 13 time constants, residual exp(-13) ~ 2e-6
        s = m.step(s, current_a, 1e-3, load_torque_nm=load_nm).state
    assert s.velocity_rad_s == pytest.approx(expected, rel=1e-5)


def test_voltage_mode_steady_state_includes_back_emf():
    # u = R i + K omega and K i = tau_c + mu omega  (eq. 5.1-5.4, L = 0, no load)
    m = arm_motor(stiction_nm=0.0)
    m = MotorModel(m.params, DriveMode.VOLTAGE)
    u, R = 12.0, 2.52
    omega = (KT * u / R - TAU_C) / (MU + KT**2 / R)
    s = MotorState()
    for _ in range(2000):
        s = m.step(s, u, 1e-3).state
    # electromechanical time constant J / (mu + K^2/R) ~ 10 ms: 2 s is converged
    assert s.velocity_rad_s == pytest.approx(omega, rel=1e-9)
    assert s.current_a == pytest.approx((u - KT * omega) / R, rel=1e-9)
    # with the 60 W inductance (5.3.1) the same steady state is reached
    mL = MotorModel(MotorParameters(KT, J, R, inductance_h=0.513e-3, viscous_nms_per_rad=MU,
                                    coulomb_nm=TAU_C), DriveMode.VOLTAGE)
    s = MotorState()
    for _ in range(20000):
        s = mL.step(s, u, 1e-4).state
    assert s.velocity_rad_s == pytest.approx(omega, rel=1e-9)


def test_current_limit_is_applied_and_reported():
    m = arm_motor(max_current_a=5.0)
    r = m.step(MotorState(), 7.0, 1e-3)
    assert r.state.current_a == 5.0 and r.current_saturated
    assert r.motor_torque_nm == pytest.approx(5.0 * KT, rel=1e-15)


def test_dual_motor_joint_shares_the_load_and_sums_the_torque():
    spec = default_description().joint(Joint.RIGHT_KNEE_PITCH)  # Table 5.2: 150 W, 2 motors
    act = GearedJointActuator.for_joint(spec)
    assert act.n_motors == 2 and act.gear_ratio == 133
    kt = 60.3e-3  # Table 5.1, 150 W
    assert act.ideal_joint_torque_nm([1.0, 2.0]) == pytest.approx(133 * kt * 3.0, rel=1e-14)
    assert act.reflected_inertia_kg_m2 == pytest.approx(2 * 138e-7 * 133**2, rel=1e-14)
    load = 10.0
    r = act.step(JointActuatorState(currents_a=(0.0, 0.0)), [3.0, 1.0], 1e-3,
                 load_torque_joint_nm=load)
    # eq. 5.5: each motor sees tau_L / 2 (motor side: / G)
    assert r.motor_load_torques_nm == pytest.approx((load / 2 / 133,) * 2, rel=1e-14)
    assert r.belt_internal_torque_nm == pytest.approx(kt * (3.0 - 1.0) / 2, rel=1e-14)
    # rigid belt: one joint acceleration, from the summed torque
    tau_net = kt * 4.0 - load / 133
    tau_thr = 2 * 48.76e-3  # both motors' Coulomb (D9), stuck -> tau_c + tau_s with tau_s = 0
    J_eq = 2 * 138e-7
    assert tau_net > tau_thr  # the case breaks away
    w = (1e-3 * tau_net - 1e-3 * tau_thr) / (J_eq + 1e-3 * 2 * 52.42e-6)
    assert r.state.velocity_rad_s == pytest.approx(w / 133, rel=1e-12)
    with pytest.raises(ConfigError, match="2 motor current"):
        act.step(JointActuatorState(), [1.0], 1e-3)


def test_actuator_limits_tables_5_2_5_3():
    spec = default_description().joint(Joint.LEFT_SHOULDER_PITCH)  # 60 W, G = 111
    act = GearedJointActuator.for_joint(spec, hard_stops=True, load_inertia_kg_m2=0.0419)
    assert act.limits.max_velocity_rad_s == 7.31  # Table 5.2
    assert act.limits.upper_rad == pytest.approx(math.radians(6))  # Table 5.3
    s = JointActuatorState(currents_a=(0.0,))
    r = None
    for _ in range(2000):
        r = act.step(s, [5.0], 1e-3)
        s = r.state
    assert s.angle_rad == pytest.approx(math.radians(6), abs=1e-15) and r.at_range_limit
    with pytest.raises(ConfigError, match="passive"):
        GearedJointActuator.for_joint(default_description().joint(Joint.RIGHT_TOE))


def test_bad_parameters_are_named():
    with pytest.raises(ConfigError, match="inertia_kg_m2"):
        MotorParameters(KT, 0.0, 1.0)
    with pytest.raises(ConfigError, match="coulomb_nm"):
        MotorParameters(KT, J, 1.0, coulomb_nm=-1.0)
