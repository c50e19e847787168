"""DSP dynamics: the seed's blend (eq. 5.31-5.33) and the closed chain."""

import numpy as np
import pinocchio as pin
import pytest

from aaubot.dynamics.dsp import ClosedChainDSP, DSPBlend, compare_dsp, rho_from_zmp
from aaubot.dynamics.rigid import FloatingBaseDynamics, pinned_toe_dynamics
from aaubot.errors import ConfigError
from aaubot.robot.joints import TOES


@pytest.mark.parametrize("zmp,rho", [((0.0, 0.0), 1.0), ((0.0, -0.28), 0.0),
                                      ((0.0, -0.14), 0.5), ((0.0, -0.07), 0.75),
                                      ((0.1, -0.14), 0.5)])
def test_rho_eq_5_32_hand_computed(zmp, rho):
    # left foot origin at (0, 0), right at (0, -0.28): hand-computed |P_R - Z| / (sum)
    assert rho_from_zmp(zmp, (0.0, 0.0), (0.0, -0.28)) == pytest.approx(rho, abs=1e-15)


def test_rho_beyond_a_foot_and_degenerate_feet():
    # past the left foot on the line of the feet: |P_R - Z| / (|P_L - Z| + |P_R - Z|) =
    # 0.38 / 0.48; a ratio of distances never leaves [0, 1], so the clip of eq. 5.33 only
    # guards rounding
    assert rho_from_zmp((0.0, 0.1), (0, 0), (0, -0.28)) == pytest.approx(0.38 / 0.48, rel=1e-14)
    with pytest.raises(ConfigError, match="feet coincide"):
        rho_from_zmp((0, 0), (0, 0), (0, 0))


def _dsp_state(rng, root="left"):
    """Zero pose (both feet flat side by side) with rates that keep both toes still."""
    th = np.zeros(19)
    cc = ClosedChainDSP(root)
    J, _ = cc.constraint(th, np.zeros(19))
    null = np.linalg.svd(J)[2][6:].T  # (19, 13) basis of the motions that keep the foot
    thd = null @ rng.uniform(-0.5, 0.5, null.shape[1])
    return th, thd


def test_blend_endpoints_are_the_ssp_models():
    rng = np.random.default_rng(8)
    th, thd = _dsp_state(rng)
    thdd = rng.uniform(-1, 1, 19)
    b = DSPBlend()
    left, right = pinned_toe_dynamics("left"), pinned_toe_dynamics("right")
    np.testing.assert_allclose(b.inverse_dynamics_nm(th, thd, thdd, rho=1.0),
                               left.inverse_dynamics_nm(th, thd, thdd), atol=1e-9)
    np.testing.assert_allclose(b.inverse_dynamics_nm(th, thd, thdd, rho=0.0),
                               right.inverse_dynamics_nm(th, thd, thdd), atol=1e-9)
    # eq. 5.31 is linear in theta'': blending torques = blending M, V, G
    t = b.terms(th, thd, rho=0.3)
    np.testing.assert_allclose(t.M @ thdd + t.V + t.G,
                               b.inverse_dynamics_nm(th, thd, thdd, rho=0.3), atol=1e-9)
    # standing still and symmetric: the ZMP is the CoM projection, between the feet
    rho = b.rho(th, np.zeros(19), np.zeros(19))
    assert 0.3 < rho < 0.7


def test_closed_chain_matches_floating_base_with_two_foot_contacts():
    """The pinned-toe model + one 6-D constraint = the free-flyer model + two 6-D
    constraints (an independent formulation of the same closed chain)."""
    rng = np.random.default_rng(9)
    th, thd = _dsp_state(rng)
    tau = rng.uniform(-20, 20, 19)
    tau[[t.index for t in TOES]] = 0.0
    cc = ClosedChainDSP("left")
    res = cc.forward_dynamics(th, thd, tau)
    assert res.constraint_residual < 1e-9
    # floating state of the same motion
    d = cc.dyn
    pin.forwardKinematics(d.model, d.data, d.q(th), d.v(thd))
    pin.updateFramePlacements(d.model, d.data)
    fid = d.model.getFrameId("pelvis")
    vb = pin.getFrameVelocity(d.model, d.data, fid, pin.ReferenceFrame.LOCAL).vector
    fb = FloatingBaseDynamics()
    q = fb.robot.q_pin(th, d.data.oMf[fid])
    v = fb.robot.v_pin(thd, vb)
    m, data = fb.model, fb.data
    M = fb.mass_matrix(q)
    h = fb.nonlinear_effects(q, v)
    tau_f = fb.joint_torque_vector(th, thd, tau)
    pin.forwardKinematics(m, data, q, v, np.zeros(m.nv))
    pin.updateFramePlacements(m, data)
    Js, gs = [], []
    for side in ("left", "right"):
        f = m.getFrameId(f"{side}_toe_link")
        Js.append(pin.computeFrameJacobian(m, data, q, f, pin.ReferenceFrame.LOCAL))
        gs.append(pin.getFrameAcceleration(m, data, f, pin.ReferenceFrame.LOCAL).vector)
    J, g = np.vstack(Js), np.concatenate(gs)
    K = np.block([[M, J.T], [J, np.zeros((12, 12))]])
    sol = np.linalg.solve(K, np.concatenate([tau_f - h, -g]))
    a_f = sol[:m.nv]
    # two KKT solves of a 38/37-unknown system: ~1e-9 of the ~1e2 rad/s^2 accelerations
    np.testing.assert_allclose(res.theta_ddot, a_f[fb.v_index], atol=1e-7)
    # and the front (right) toe's contact wrench agrees
    np.testing.assert_allclose(res.contact_wrench, -sol[m.nv + 6:], atol=1e-6)


def test_closed_chain_inverse_reproduces_the_motion():
    rng = np.random.default_rng(10)
    th, thd = _dsp_state(rng)
    tau = rng.uniform(-20, 20, 19)
    tau[[t.index for t in TOES]] = 0.0
    cc = ClosedChainDSP("left")
    res = cc.forward_dynamics(th, thd, tau)
    tau_inv, _ = cc.inverse_dynamics_nm(th, thd, res.theta_ddot)
    # least-norm torques differ from tau by an internal force, but drive the same motion
    res2 = cc.forward_dynamics(th, thd, tau_inv)
    np.testing.assert_allclose(res2.theta_ddot, res.theta_ddot, atol=1e-7)
    assert np.linalg.norm(tau_inv) <= np.linalg.norm(tau) + 1e-9


def test_blend_violates_the_closed_chain_and_the_comparison_reports_it():
    rng = np.random.default_rng(11)
    th, thd = _dsp_state(rng)
    fb_tau = pinned_toe_dynamics("left").gravity_nm(th)  # roughly what standing needs
    fb_tau[[t.index for t in TOES]] = 0.0
    c = compare_dsp(th, thd, fb_tau)
    assert c.closed_constraint_residual < 1e-9
    # the blend lets the front foot accelerate off its place (seed 5.5.3 approximation)
    assert c.blend_constraint_residual > 1e3 * max(c.closed_constraint_residual, 1e-12)
    assert 0.0 <= c.rho_zmp <= 1.0 and c.acceleration_difference > 0


def test_zmp_of_the_pinned_model_matches_the_floating_rnea_zmp():
    """The blend's rho uses the ZMP from the pinned model's momentum rate; the kinematics
    package computes it from the free-flyer RNEA wrench (eq. 2.6): same motion, same ZMP."""
    from aaubot.kinematics.model import default_model
    from aaubot.kinematics.zmp import zmp_rnea

    rng = np.random.default_rng(12)
    d = pinned_toe_dynamics("left")
    robot = default_model()
    b = DSPBlend("left")
    for _ in range(3):
        th = rng.uniform(-0.2, 0.2, 19)
        thd = rng.uniform(-0.5, 0.5, 19)
        thdd = rng.uniform(-0.5, 0.5, 19)
        pin.forwardKinematics(d.model, d.data, d.q(th), d.v(thd), d.v(thdd))
        pin.updateFramePlacements(d.model, d.data)
        fid = d.model.getFrameId("pelvis")
        vb = pin.getFrameVelocity(d.model, d.data, fid, pin.ReferenceFrame.LOCAL).vector
        ab = pin.getFrameAcceleration(d.model, d.data, fid, pin.ReferenceFrame.LOCAL).vector
        q = robot.q_pin(th, d.data.oMf[fid])
        ref = zmp_rnea(robot, q, robot.v_pin(thd, vb), robot.v_pin(thdd, ab))
        zmp, _, _ = b.zmp_and_feet(th, thd, thdd)
        # the pinned model leaves out the welded toe's own motion (none) but keeps its
        # weight: the two agree to rounding
        np.testing.assert_allclose(zmp, ref, atol=1e-9)
