"""Foot contact model of seed App. D (eq. D.1-D.16) against hand-computed cases."""

import numpy as np
import pytest

from aaubot.dynamics.contact import (
    FootContactParameters,
    FootRegion,
    FootState,
    contact_region,
    foot_wrench,
)
from aaubot.dynamics.phases import SupportPhase as P
from aaubot.errors import ConfigError

PRM = FootContactParameters()  # seed D.1-D.8, D.16 values
KT = 68.47 * 9.81 / 0.001  # D.1 (with g = 9.81, deviation D11)


def test_coefficients_d1_to_d8():
    assert PRM.translational_stiffness_n_per_m == pytest.approx(KT, rel=1e-15)
    # half of the robot's weight on one foot -> F_z = k_t dL (D.5 weight 1.0 on z)
    pen = 0.5e-3
    w = foot_wrench(FootState.make([0.0, 0.0, -pen]), P.SSP_L, "left")
    np.testing.assert_allclose(w.force_n, [0.0, 0.0, KT * pen], rtol=1e-14)
    # damping scales with penetration (D.6): c_t * 1.0 * pen / L_max, opposing a downward
    # velocity
    w = foot_wrench(FootState.make([0, 0, -pen], velocity_m_s=[0, 0, -0.01]), P.SSP_L, "left")
    assert w.force_n[2] == pytest.approx(KT * pen + 7000 * pen / 1e-3 * 0.01, rel=1e-14)


def test_tangential_spring_and_rotational_spring_d5_d7():
    pen, dx = 0.8e-3, 1e-5
    st = FootState.make([dx, 0, -pen], rpy_rad=[0.0, 1e-4, 2e-4], reference_position_m=[0, 0, 0])
    w = foot_wrench(st, P.SSP_R, "right", FootContactParameters(drop_traction_when_lifting=False))
    assert w.force_n[0] == pytest.approx(-0.5 * KT * dx, rel=1e-14)  # D.5 weight 0.5 on x
    # D.7: moment -k_r w (theta); My = -5000e-4 = -0.5 N m is within the CoP limits
    np.testing.assert_allclose(w.moment_nm, [0.0, -5000 * 1e-4, -0.5 * 5000 * 2e-4], rtol=1e-12,
                               atol=1e-12)
    assert not w.cop_clipped and not w.friction_clipped


def test_unilateral_d13():
    # foot pulled up fast while barely touching: the spring-damper force would pull
    st = FootState.make([0, 0, -1e-5], velocity_m_s=[0, 0, 1.0])
    w = foot_wrench(st, P.SSP_L, "left")
    assert np.all(w.force_n == 0) and np.all(w.moment_nm == 0) and w.unilateral_clipped
    assert w.raw_force_n[2] < 0
    # above the ground: no contact at all
    assert not foot_wrench(FootState.make([0, 0, 0.01]), P.SSP_L, "left").in_contact


def test_cop_limits_d14_d15():
    pen = 0.5e-3
    fz = KT * pen
    # a big pitch-down foot rotation asks for a moment beyond the heel edge
    st = FootState.make([0, 0, -pen], rpy_rad=[0.0, -0.5, 0.0])
    w = foot_wrench(st, P.SSP_L, "left")
    # M_y = -x_cop F_z clipped at the heel: x_cop = heel_x = -0.245 m (description, D5)
    assert w.moment_nm[1] == pytest.approx(0.245 * fz, rel=1e-12) and w.cop_clipped
    assert w.cop_m[0] == pytest.approx(-0.245, rel=1e-12)
    # the other way, the toe tip (+0.060 m) limits it
    w = foot_wrench(FootState.make([0, 0, -pen], rpy_rad=[0, 0.5, 0]), P.SSP_L, "left")
    assert w.moment_nm[1] == pytest.approx(-0.060 * fz, rel=1e-12)
    # standing on the toe only (SSP-L-T): the CoP stays on the toe plate [0, 0.06]
    w = foot_wrench(FootState.make([0, 0, -pen], rpy_rad=[0, -0.5, 0]), P.SSP_L_T, "left")
    assert w.moment_nm[1] == pytest.approx(0.0, abs=1e-12) and w.region is FootRegion.TOE
    # roll: |M_x| <= d3 F_z with d3 = half the sole width 0.0555 m
    w = foot_wrench(FootState.make([0, 0, -pen], rpy_rad=[-0.5, 0, 0]), P.SSP_L, "left")
    assert w.moment_nm[0] == pytest.approx(0.0555 * fz, rel=1e-12)
    # the limits are applied in the foot's heading: yaw 90 deg swaps the world axes
    st = FootState.make([0, 0, -pen], rpy_rad=[0, 0, np.pi / 2])
    st = FootState(st.position_m, st.velocity_m_s, np.array([0, 0, np.pi / 2]),
                   np.array([0.0, -1.0, 0.0]), st.reference_position_m)
    w = foot_wrench(st, P.SSP_L, "left")
    # world -y rotation rate = heading +x (roll) damping: limited by d3, not by the heel
    assert abs(w.moment_nm[1]) == pytest.approx(0.0555 * fz, rel=1e-12)


def test_friction_cone_d16():
    pen = 0.5e-3
    st = FootState.make([0.01, 0.0, -pen], reference_position_m=[0, 0, 0])  # 1 cm slip
    w = foot_wrench(st, P.SSP_L, "left")
    assert w.friction_clipped
    assert np.hypot(*w.force_n[:2]) == pytest.approx(0.5 * w.force_n[2], rel=1e-12)
    assert w.force_n[0] < 0  # opposes the slip


def test_traction_dropped_when_lifting():
    st = FootState.make([1e-5, 0, -0.5e-3], velocity_m_s=[0, 0, 0.001],
                        reference_position_m=[0, 0, 0])
    w = foot_wrench(st, P.SSP_L, "left")
    assert w.force_n[0] == 0 and w.force_n[2] > 0


@pytest.mark.parametrize("phase,left,right", [
    (P.SSP_L, FootRegion.FLAT, FootRegion.NONE),
    (P.SSP_R_T, FootRegion.NONE, FootRegion.TOE),
    (P.DSP_L, FootRegion.FLAT, FootRegion.FLAT),
    (P.DSP_L_T, FootRegion.TOE, FootRegion.FLAT),
    (P.DSP_R_TH, FootRegion.HEEL, FootRegion.TOE),
])
def test_contact_regions_by_phase(phase, left, right):
    assert contact_region(phase, "left") is left
    assert contact_region(phase, "right") is right
    st = FootState.make([0, 0, -1e-4])
    assert foot_wrench(st, phase, "left").in_contact == (left is not FootRegion.NONE)


def test_seed_literal_sets_d9_d12():
    seed = FootContactParameters(contact_sets="seed")
    st = FootState.make([0, 0, -1e-4], rpy_rad=[0, 1e-3, 0])
    # D.10: no force on the right foot in SSP-L-T (q3) ... but D.12 lists q3 for its moment;
    # without a force D.13/D.14 leave nothing
    assert not foot_wrench(st, P.SSP_L_T, "right", seed).in_contact
    # D.9: the left foot has no force in its own toe phase SSP-L-T (q3), unlike physics
    assert not foot_wrench(st, P.SSP_L_T, "left", seed).in_contact
    assert foot_wrench(st, P.SSP_L_T, "left").in_contact


def test_moment_about_another_point():
    w = foot_wrench(FootState.make([0, 0, -0.5e-3]), P.SSP_L, "left")
    com = np.array([-0.132, 0.0, 0.076])  # foot CoM from the toe joint (Table 5.4 b2)
    m = w.moment_about(com)
    np.testing.assert_allclose(m, np.cross(w.reference_point_m - com, w.force_n), atol=1e-9)


def test_bad_parameters():
    with pytest.raises(ConfigError, match="contact_sets"):
        FootContactParameters(contact_sets="both")
    with pytest.raises(ConfigError, match="side"):
        contact_region(P.SSP_L, "middle")


def test_defaults_match_the_robot_description():
    d = FootContactParameters.from_description()
    assert d.heel_x_m == pytest.approx(PRM.heel_x_m, abs=1e-12)
    assert d.toe_tip_x_m == pytest.approx(PRM.toe_tip_x_m, abs=1e-12)
    assert d.half_width_m == pytest.approx(PRM.half_width_m, abs=1e-12)
    assert d.total_mass_kg == pytest.approx(68.47, abs=0.02)  # seed 68.47 vs 68.46 (D1)
