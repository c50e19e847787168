"""EPOS amplifier emulation: units, gains (Table 7.1), trajectory generator, limits."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aaubot.robot.description import MOTORS, MotorSize
from aaubot.robotio.interface import AmplifierMode
from aaubot.sim.amplifier import (
    COUNTS_PER_TURN,
    Amplifier,
    AmplifierConfig,
    PositionGains,
    ProfileParams,
    TrapezoidalProfile,
    WebotsServo,
    qc_to_rad,
    rad_s_to_rpm,
    rad_to_qc,
    rpm_to_rad_s,
)

M60 = MOTORS[MotorSize.W60]
DT = 1e-3


def test_encoder_counts_per_turn_is_2048_pulses_times_4():
    # seed 3.3: 2048 pulses per turn; quadrature x4 (firmware 'Position units').
    assert COUNTS_PER_TURN == 8192
    assert rad_to_qc(2 * math.pi) == pytest.approx(8192, abs=1e-9)
    assert qc_to_rad(rad_to_qc(0.123)) == pytest.approx(0.123, abs=1e-15)
    assert rpm_to_rad_s(60.0) == pytest.approx(2 * math.pi, abs=1e-12)
    assert rad_s_to_rpm(rpm_to_rad_s(1234.5)) == pytest.approx(1234.5, abs=1e-9)


def test_table_7_1_gains_in_table_units():
    g = PositionGains()
    # K_P/(k_SP k_s) = 100/8 mA/qc; K_I/(k_SI k_s) = 10/64 mA/(qc sample);
    # K_D/(k_SD k_s) = 200/2 mA/(qc/sample)  (Table 7.1).
    assert g.kp_ma_per_qc == 12.5
    assert g.ki_ma_per_qc_sample == 10 / 64
    assert g.kd_ma_per_qc == 100.0


def test_position_mode_pid_first_two_samples():
    amp = Amplifier(M60, 111.0, name="arm")
    amp.set_mode(AmplifierMode.POSITION)
    amp.update(DT, 0.0, 0.0)  # references the encoder at 0
    amp.set_position_target_qc(8)
    # Sample 1: e = 8, sum e = 16 (the reference sample had e = 8 too? no: target set
    # after it, so sum = 8), de = 8 - 0.
    amp2 = Amplifier(M60, 111.0)
    amp2.set_mode(AmplifierMode.POSITION)
    amp2.set_position_target_qc(8)
    i1 = amp2.update(DT, 0.0, 0.0)
    assert i1 == pytest.approx(1e-3 * 8 * (12.5 + 10 / 64 + 100.0), rel=1e-12)
    i2 = amp2.update(DT, 0.0, 0.0)
    assert i2 == pytest.approx(1e-3 * (8 * 12.5 + 16 * 10 / 64), rel=1e-12)


def test_current_mode_clips_to_current_limit_and_gives_kt_i_g():
    amp = Amplifier(M60, 200.0)
    amp.set_mode(AmplifierMode.CURRENT)
    amp.set_current_target(2.0)
    assert amp.update(DT, 0.0, 0.0) == 2.0
    assert amp.joint_torque_nm() == pytest.approx(53.8e-3 * 2.0 * 200.0, rel=1e-12)
    amp.set_current_target(-50.0)
    assert amp.update(DT, 0.0, 0.0) == -M60.max_current_a  # D7 limit


def test_disabled_gives_zero_current():
    amp = Amplifier(M60, 200.0)
    amp.set_current_target(3.0)
    assert amp.update(DT, 1.0, 1.0) == 0.0


def test_speed_limit_cuts_driving_current_not_braking():
    amp = Amplifier(M60, 200.0, max_speed_rad_s=800.0)
    amp.set_mode(AmplifierMode.CURRENT)
    amp.set_current_target(1.0)
    assert amp.update(DT, 0.0, 700.0) == 1.0
    assert amp.update(DT, 0.0, 840.0) == pytest.approx(0.5, rel=1e-12)  # half-way in band
    assert amp.update(DT, 0.0, 900.0) == 0.0
    amp.set_current_target(-1.0)
    assert amp.update(DT, 0.0, 900.0) == -1.0  # braking is always allowed


def test_following_error_faults_and_reset_clears():
    amp = Amplifier(M60, 111.0)
    amp.set_mode(AmplifierMode.POSITION)
    amp.update(DT, 0.0, 0.0)
    amp.set_position_target_qc(2001)  # > 0x6065 default 2000 qc
    assert amp.update(DT, 0.0, 0.0) == 0.0
    assert amp.fault and "0x8611" in amp.fault_reason
    assert amp.update(DT, 0.0, 0.0) == 0.0
    amp.fault_reset()
    assert not amp.fault
    assert amp.update(DT, qc_to_rad(2001), 0.0) == pytest.approx(0.0, abs=1e-12)


def test_feed_forward_currents_follow_table_7_1_units():
    # P, I, D off: the current is exactly K_w w_d + K_a a_d (uA per rad/s, rad/s^2).
    cfg = AmplifierConfig(position_gains=PositionGains(p_gain=0, i_gain=0, d_gain=0))
    amp = Amplifier(M60, 111.0, cfg)
    amp.set_profile(ProfileParams(100.0, 1000.0, 1000.0))
    amp.set_mode(AmplifierMode.PROFILE_POSITION)
    amp.update(DT, 0.0, 0.0)
    amp.set_position_target(50.0)  # rad
    for k in range(1, 50):  # accelerating for 0.1 s
        i = amp.update(DT, 0.0, 0.0)
        w_d = 1000.0 * k * DT
        assert amp.velocity_demand_rad_s == pytest.approx(w_d, rel=1e-9)
        assert i == pytest.approx(1e-6 * (1600.0 * w_d + 1000.0 * 1000.0), rel=1e-9)


def _run_profile(distance, vmax, acc, dec, max_steps=200000):
    tr = TrapezoidalProfile(0.0)
    tr.target = distance
    ps, vs, accs = [0.0], [0.0], []
    for _ in range(max_steps):
        tr.update(DT, vmax, acc, dec)
        ps.append(tr.position)
        vs.append(tr.velocity)
        accs.append(tr.acceleration)
        if tr.done:
            break
    return ps, vs, accs


def test_trapezoid_duration_matches_closed_form():
    d, v, a = 10.0, 5.0, 20.0
    ps, vs, _ = _run_profile(d, v, a, a)
    t_analytic = d / v + v / a  # trapezoid with equal ramps
    # the discrete profile may differ from the continuous one by the final partial sample
    assert (len(ps) - 1) * DT == pytest.approx(t_analytic, abs=2 * DT)
    assert max(vs) == pytest.approx(v, rel=1e-12)
    assert ps[-1] == d


def test_short_move_is_a_triangle():
    d, a = 0.1, 10.0
    _, vs, _ = _run_profile(d, 100.0, a, a)
    # peak velocity sqrt(d a) of the triangular profile, within one sample of acceleration
    assert max(vs) == pytest.approx(math.sqrt(d * a), abs=a * DT * 1.5)


@settings(max_examples=60, deadline=None)
@given(st.floats(-20.0, 20.0).filter(lambda x: abs(x) > 1e-3), st.floats(0.5, 50.0),
       st.floats(5.0, 500.0), st.floats(5.0, 500.0))
def test_profile_reaches_target_within_limits(distance, vmax, acc, dec):
    ps, vs, accs = _run_profile(distance, vmax, acc, dec)
    assert ps[-1] == distance and vs[-1] == 0.0
    assert max(abs(v) for v in vs) <= vmax * (1 + 1e-12)
    # acceleration bounded by the larger limit, except on the single arrival sample, where
    # the generator snaps onto the target from a speed of at most one deceleration step
    # (so at most two steps' worth of deceleration in that sample)
    lim = max(acc, dec) * (1 + 1e-9)
    assert all(abs(x) <= lim for x in accs[:-1])
    assert abs(accs[-1]) <= 2 * lim
    # never overshoots: position stays between start and target
    lo, hi = min(0.0, distance), max(0.0, distance)
    assert all(lo - 1e-12 <= p <= hi + 1e-12 for p in ps)


def test_closed_loop_on_a_pure_inertia_reaches_target_count():
    # Motor + reflected load as a pure inertia: J dw/dt = K_T i (no friction).
    J = 5e-5  # kg m^2 at the motor (rotor 3.45e-6 + arm inertia / G^2, App. A.1 order)
    amp = Amplifier(M60, 111.0)
    amp.set_mode(AmplifierMode.PROFILE_POSITION)
    theta = omega = 0.0
    amp.update(DT, theta, omega)
    target = 111.0 * math.radians(10.0)
    amp.set_position_target(target)
    for _ in range(3000):
        i = amp.update(DT, theta, omega)
        omega += M60.torque_constant_nm_per_a * i / J * DT
        theta += omega * DT
    assert amp.target_reached
    # zero steady-state error: within one quadcount of the rounded target
    assert abs(amp.position_actual_qc - round(rad_to_qc(target))) <= 1


def test_profile_velocity_ramps_at_profile_acceleration():
    amp = Amplifier(M60, 111.0, max_speed_rad_s=800.0)
    amp.set_profile(ProfileParams(100.0, 200.0, 200.0))
    amp.set_mode(AmplifierMode.PROFILE_VELOCITY)
    amp.update(DT, 0.0, 0.0)
    amp.set_velocity_target(50.0)
    for _ in range(100):
        amp.update(DT, 0.0, 0.0)
    assert amp.velocity_demand_rad_s == pytest.approx(200.0 * 0.1, rel=1e-9)
    for _ in range(200):
        amp.update(DT, 0.0, 0.0)
    assert amp.velocity_demand_rad_s == 50.0 and amp.target_reached


def test_webots_servo_eq_7_17():
    s = WebotsServo()  # seed: gain 10, max torque 150 N m
    # V_c = 10 * 0.01 = 0.1 rad/s; tau = m (V_c - v)/h + b
    assert s.torque_nm(0.01, 0.0, 0.0, 0.5, 2.0, 1e-3) == pytest.approx(0.5 * 0.1 / 1e-3 + 2.0)
    assert s.torque_nm(1.0, 0.0, 0.0, 0.5, 0.0, 1e-3) == 150.0


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match="velocity_rad_s"):
        ProfileParams(velocity_rad_s=0.0)
    amp = Amplifier(M60, 111.0, name="left_shoulder_pitch")
    with pytest.raises(ValueError, match="left_shoulder_pitch"):
        amp.set_position_target(float("nan"))


def test_epos_unit_setters_and_readings():
    amp = Amplifier(M60, 111.0)
    amp.set_mode(AmplifierMode.CURRENT)
    amp.set_current_target_ma(1500)
    amp.update(DT, 0.0, rpm_to_rad_s(1234.4))
    assert amp.current_actual_ma == 1500 and amp.velocity_actual_rpm == 1234
    amp.set_current_limit(1.0)
    assert amp.update(DT, 0.0, 0.0) == 1.0


def test_position_mode_takes_external_feed_forward():
    cfg = AmplifierConfig(position_gains=PositionGains(p_gain=0, i_gain=0, d_gain=0))
    amp = Amplifier(M60, 111.0, cfg)
    amp.set_mode(AmplifierMode.POSITION)
    amp.set_position_target_qc(0, velocity_ff_rad_s=100.0, acceleration_ff_rad_s2=50.0)
    # 1600 uA/(rad/s) * 100 + 1000 uA/(rad/s^2) * 50 = 0.21 A  (Table 7.1 factors)
    assert amp.update(DT, 0.0, 0.0) == pytest.approx(0.21, rel=1e-12)
