"""Torso LQG (seed eq. 7.24-7.36) and the ZMP PI outer loop (Fig. 7.17, eq. 7.39-7.41)."""

import numpy as np
import pytest

from aaubot.control.config import control_config
from aaubot.control.torso import TorsoController, TorsoModel
from aaubot.control.zmp_pi import ZmpPIConfig, ZmpPIController
from aaubot.robot.description import DEG, GRAVITY_M_S2, default_description
from aaubot.robot.joints import Joint

DESC = default_description()
SEED_WEIGHTS = {"torso.q_kalman": "[1e-5, 1e-5, 1e-5, 1e-5]", "torso.r_kalman": "1e-4",
                "torso.q_cost": "[500, 500, 2000, 2000]", "torso.r_cost": "500"}


def test_model_parameters_of_eq_7_30_and_7_31():
    cfg = control_config({"torso.include_armature": "false", "torso.viscous_friction_nms": "1"})
    m = TorsoModel.from_config(cfg["torso"])
    b = np.hypot(0.019, 0.341)  # |b_t| of eq. 7.40
    assert m.com_distance_m == pytest.approx(b, rel=1e-12)
    assert m.inertia_kg_m2[0] == pytest.approx(0.826 + 21.6 * b * b)  # J_x, joint 16 (roll)
    assert m.inertia_kg_m2[1] == pytest.approx(0.586 + 21.6 * b * b)  # J_y, joint 17 (pitch)
    A, B, _ = m.state_space()
    assert A[2, 0] == pytest.approx(b * 21.6 * GRAVITY_M_S2 / m.inertia_kg_m2[0])  # eq. 7.28
    assert A[3, 3] == pytest.approx(-1.0 / m.inertia_kg_m2[1])
    with_arm = TorsoModel.from_config(control_config()["torso"])
    assert with_arm.inertia_kg_m2[1] - m.inertia_kg_m2[1] == pytest.approx(
        DESC.joint(Joint.WAIST_PITCH).reflected_rotor_inertia_kg_m2)


@pytest.mark.parametrize("weights, tol_deg", [({}, 0.01), (SEED_WEIGHTS, 0.06)])
def test_torso_lqg_tracks_a_5_degree_step_on_its_model(weights, tol_deg):
    """Nonlinear eq. 7.26 (sin theta, viscous friction), the LQG at 4 ms: zero steady-state
    error from N_x, N_u (the model has no Coulomb friction, as the seed's)."""
    cfg = control_config(weights)["torso"]
    ctl = TorsoController(cfg, 0.004)
    m = ctl.model
    x = np.zeros(4)
    r = np.array([5 * DEG, 5 * DEG])
    for _ in range(int(8.0 / 0.004)):  # 8 s
        i = ctl.update(x[:2], r)
        tau = i * np.array(m.torque_per_ampere_nm)
        g = m.mass_kg * GRAVITY_M_S2 * m.com_distance_m
        for _ in range(4):  # 1 ms Euler substeps of the plant
            acc = (tau + np.sin(x[:2]) * g - np.array(m.viscous_nms) * x[2:]) / np.array(
                m.inertia_kg_m2)
            x[2:] += 1e-3 * acc
            x[:2] += 1e-3 * x[2:]
    # the linear design misses m g |b| (theta - sin theta) = 0.008 N m at 5 deg; the soft
    # seed gains (net ~72 N m/rad) and their slow Kalman filter leave a few hundredths of a
    # degree, the tuned ones (~2000 N m/rad) well under 0.01 deg
    np.testing.assert_allclose(x[:2], r, atol=tol_deg * DEG)


def test_seed_weights_are_too_soft_for_the_gear_friction():
    """Eq. 7.34-7.35 give a stiffness L_theta of ~144 N m/rad, of which gravity takes
    m g |b_t| = 72 N m/rad: the 14.6 N m Coulomb friction of joints 16/17 (D9) holds the torso
    up to 11 deg off -- the sag measured in the walk (docs/control.md)."""
    seed = TorsoController(control_config(SEED_WEIGHTS)["torso"], 0.004)
    tuned = TorsoController(control_config()["torso"], 0.004)
    m = seed.model
    g = m.mass_kg * GRAVITY_M_S2 * m.com_distance_m
    coulomb = DESC.joint(Joint.WAIST_PITCH).coulomb_friction_nm
    dead_seed = coulomb / (seed.design.L[1, 1] - g)
    dead_tuned = coulomb / (tuned.design.L[1, 1] - g)
    assert np.degrees(dead_seed) > 5.0
    assert np.degrees(dead_tuned) < 0.5


def test_zmp_pi_bounds_are_eq_7_39_to_7_41_with_the_tables_joint_axes():
    pi = ZmpPIController(ZmpPIConfig(total_mass_kg=70.0, joint_margin_rad=0.0,
                                     torso_com_distance_m=np.hypot(0.019, 0.341)))
    (xl, xh), (yl, yh) = pi.bounds(0.0, 0.0)
    k = np.hypot(0.019, 0.341) * 21.6 / 70.0
    assert xh == pytest.approx(np.sin(56 * DEG) * k)  # 0.087 m, the seed's "y" of eq. 7.41
    assert yh == pytest.approx(np.sin(13 * DEG) * k)  # 0.024 m, the seed's "x" of eq. 7.40
    assert xh == pytest.approx(0.087, abs=5e-4) and yh == pytest.approx(0.024, abs=5e-4)
    assert xl == pytest.approx(-np.sin(1 * DEG) * k) and yl == pytest.approx(-np.sin(11 * DEG) * k)


def test_zmp_pi_integrates_and_saturates_without_windup():
    pi = ZmpPIController(ZmpPIConfig(p_gain=0.0, i_gain_per_s=2.0, filter_time_constant_s=0.0),
                         period_s=0.004)
    ref, est = np.array([0.01, 0.0]), np.array([0.0, 0.0])  # ZMP 1 cm behind the reference
    for _ in range(125):  # 0.5 s: shift = I * e * t = 2 * 0.01 * 0.5
        d_roll, d_pitch = pi.update(ref, est, 0.0, 0.0, 0.0)
    assert pi.shift_m[0] == pytest.approx(0.01, rel=1e-9)
    assert d_pitch == pytest.approx(np.arcsin(0.01 / pi.lever_m)) and d_pitch > 0  # lean fwd
    assert d_roll == pytest.approx(0.0)
    for _ in range(20000):  # long saturation: output at the bound, integrator stopped
        pi.update(ref, est, 0.0, 0.0, 0.0)
    (_, xh), _ = pi.bounds(0.0, 0.0)
    # the integrator stops at the last step that stayed inside: within one step I e dt
    assert xh - 2.0 * 0.01 * 0.004 <= pi.shift_m[0] <= xh
    pi.update(-ref, est, 0.0, 0.0, 0.0)  # error reverses: leaves the bound at once
    assert pi.shift_m[0] < xh


def test_zmp_pi_turns_the_error_into_the_torso_heading():
    pi = ZmpPIController(ZmpPIConfig(p_gain=0.0, i_gain_per_s=1.0, filter_time_constant_s=0.0))
    # torso yawed +90 deg: a world +y error is the torso's +x (lean forward = pitch)
    pi.update(np.array([0.0, 0.01]), np.zeros(2), np.pi / 2, 0.0, 0.0)
    assert pi.shift_m[0] > 0 and abs(pi.shift_m[1]) < 1e-12
