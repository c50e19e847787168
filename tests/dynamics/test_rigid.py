"""Rigid-body dynamics (seed 5.5, eq. 5.25-5.28): pinned-toe and floating-base models."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from aaubot.dynamics.rigid import FloatingBaseDynamics, PinnedToeDynamics, pinned_toe_dynamics
from aaubot.errors import ConfigError
from aaubot.kinematics.model import default_model
from aaubot.robot.joints import Joint
from aaubot.robot.model_files import mjcf_text

SIDES = ["right", "left"]


def random_state(rng, scale=0.5):
    return rng.uniform(-scale, scale, 19), rng.uniform(-1, 1, 19), rng.uniform(-3, 3, 19)


@pytest.mark.parametrize("side", SIDES)
def test_pinned_model_kinematics_match_the_floating_model(side):
    d = pinned_toe_dynamics(side)
    r = default_model()
    rng = np.random.default_rng(1)
    for _ in range(5):
        th = rng.uniform(-0.6, 0.6, 19)
        qf = r.q_pin(th)
        toe = r.frame_pose(qf, f"{side}_toe_link")
        qf = r.q_pin(th, toe.inverse())  # floating model with that toe at the origin
        pin.framesForwardKinematics(r.model, r.data, qf)
        pin.framesForwardKinematics(d.model, d.data, d.q(th))
        for f in r.model.frames:
            if f.type in (pin.FrameType.BODY, pin.FrameType.OP_FRAME):
                a = r.data.oMf[r.model.getFrameId(f.name)].homogeneous
                b = d.data.oMf[d.model.getFrameId(f.name)].homogeneous
                # same kinematic chain, different composition order: rounding only
                np.testing.assert_allclose(b, a, atol=1e-12, err_msg=f.name)
    # the reversed joints are the chain from the support toe up to the pelvis (Table 5.6)
    prefix = "right" if side == "right" else "left"
    assert set(d.rerooted.reversed_joints) == {
        f"{prefix}_{n}" for n in ("toe", "ankle_roll", "ankle_pitch", "knee_pitch", "hip_pitch",
                                  "hip_roll", "hip_yaw")}


@pytest.mark.parametrize("side", SIDES)
def test_pinned_dynamics_equal_the_constrained_floating_dynamics(side):
    """M, V, G of the pinned model = N^T (floating-base terms) with N the null space of the
    toe constraint (v_base = -J_b^-1 J_j theta'), and tau = N^T rnea_floating."""
    d = pinned_toe_dynamics(side)
    fb = FloatingBaseDynamics()
    rng = np.random.default_rng(2)
    for _ in range(3):
        th, thd, thdd = random_state(rng)
        # floating state consistent with the pinned toe: the pelvis motion of the pinned model
        q_p, v_p, a_p = d.q(th), d.v(thd), d.v(thdd)
        pin.forwardKinematics(d.model, d.data, q_p, v_p, a_p)
        pin.updateFramePlacements(d.model, d.data)
        fid = d.model.getFrameId("pelvis")
        base = d.data.oMf[fid]
        vb = pin.getFrameVelocity(d.model, d.data, fid, pin.ReferenceFrame.LOCAL).vector
        ab = pin.getFrameAcceleration(d.model, d.data, fid, pin.ReferenceFrame.LOCAL).vector
        q = fb.robot.q_pin(th, base)
        v = fb.robot.v_pin(thd, vb)
        a = fb.robot.v_pin(thdd, ab)
        # the toe link is at rest in the floating model too
        pin.forwardKinematics(fb.model, fb.data, q, v, a)
        tid = fb.model.getFrameId(f"{side}_toe_link")
        pin.updateFramePlacements(fb.model, fb.data)
        assert np.abs(pin.getFrameVelocity(fb.model, fb.data, tid).vector).max() < 1e-12
        # N: (25 x 19)
        J = pin.computeFrameJacobian(fb.model, fb.data, q, tid, pin.ReferenceFrame.LOCAL)
        Jb, Jj = J[:, :6], J[:, fb.v_index]
        N = np.zeros((25, 19))
        N[:6] = -np.linalg.solve(Jb, Jj)
        N[fb.v_index, np.arange(19)] = 1.0
        np.testing.assert_allclose(N @ thd, v, atol=1e-12)
        # rounding of terms up to ~1e3 N m: 1e-9 relative headroom
        M_ref = N.T @ fb.mass_matrix(q) @ N
        np.testing.assert_allclose(d.mass_matrix(th), M_ref, atol=1e-9)
        np.testing.assert_allclose(d.gravity_nm(th), N.T @ fb.gravity(q), atol=1e-9)
        tau_ref = N.T @ fb.inverse_dynamics(q, v, a)
        np.testing.assert_allclose(d.inverse_dynamics_nm(th, thd, thdd), tau_ref, atol=1e-9)


def test_eq_5_25_decomposition_and_forward_inverse_consistency():
    d = pinned_toe_dynamics("right")
    rng = np.random.default_rng(3)
    th, thd, thdd = random_state(rng)
    tau = d.mass_matrix(th) @ thdd + d.coriolis_nm(th, thd) + d.gravity_nm(th)
    np.testing.assert_allclose(d.inverse_dynamics_nm(th, thd, thdd), tau, atol=1e-9)
    # eq. 5.28: forward dynamics with friction and springs inverts tau_M - tau_F + tau_s
    tau_m = rng.uniform(-50, 50, 19)
    tau_m[[Joint.RIGHT_TOE.index, Joint.LEFT_TOE.index]] = 0.0
    acc = d.forward_dynamics(th, thd, tau_m)
    lhs = tau_m - d.friction_torque_nm(thd) + d.toe_spring_torque_nm(th, thd)
    np.testing.assert_allclose(d.inverse_dynamics_nm(th, thd, acc), lhs, atol=1e-8)
    # eq. 5.26 viscous friction on joint 4: n mu_m G^2 = 2 * 52.42e-6 * 133^2 (D9)
    assert d.viscous_nms[Joint.RIGHT_KNEE_PITCH.index] == pytest.approx(2 * 52.42e-6 * 133**2)
    # the armature is in M: rotor inertia of joint 4 = 2 * 138e-7 * 133^2 (Tables 5.1, 5.2)
    d2 = PinnedToeDynamics("right", armature=False)
    k = Joint.RIGHT_KNEE_PITCH.index
    dM = d.mass_matrix(th) - d2.mass_matrix(th)
    assert dM[k, k] == pytest.approx(2 * 138e-7 * 133**2, rel=1e-12)
    assert np.count_nonzero(np.abs(dM) > 1e-12) == 17  # diagonal of the 17 actuated joints
    with pytest.raises(ConfigError, match="19 joint angles"):
        d.mass_matrix(np.zeros(17))


def _energy_drift(f_rhs, x0, energy, t_end=1.0):
    sol = solve_ivp(f_rhs, (0.0, t_end), x0, method="DOP853", rtol=1e-11, atol=1e-11,
                    dense_output=False, t_eval=np.linspace(0, t_end, 51))
    assert sol.success
    e = np.array([energy(x) for x in sol.y.T])
    ke = np.array([energy(x, kinetic=True) for x in sol.y.T])
    return np.abs(e - e[0]).max(), np.ptp(ke)


@pytest.mark.parametrize("side", SIDES)
def test_energy_is_conserved_pinned_frictionless(side):
    d = pinned_toe_dynamics(side)
    rng = np.random.default_rng(4)
    th0, thd0, _ = random_state(rng, 0.3)
    zero = np.zeros(19)

    def rhs(_t, x):
        return np.concatenate([x[19:], d.forward_dynamics(x[:19], x[19:], zero,
                                                          friction=False)])

    def energy(x, kinetic=False):
        ke, pe = d.energy_j(x[:19], x[19:])
        return ke if kinetic else ke + pe

    drift, ke_range = _energy_drift(rhs, np.concatenate([th0, thd0]), energy)
    # the robot falls over its pinned toe: hundreds of J change hands between potential
    # and kinetic energy; DOP853 at rtol 1e-11 keeps the total to ~1e-7 of that
    assert ke_range > 100
    assert drift < 1e-6 * ke_range
    # with the joint friction and toe dampers (D8, D9) back on, the energy must decrease
    d_rhs = lambda _t, x: np.concatenate([x[19:], d.forward_dynamics(x[:19], x[19:], zero)])  # noqa: E731
    sol = solve_ivp(d_rhs, (0, 0.2), np.concatenate([th0, thd0]), rtol=1e-9, atol=1e-9)
    assert energy(sol.y[:, -1]) < energy(sol.y[:, 0])


def test_energy_is_conserved_floating_base_free_flight():
    fb = FloatingBaseDynamics()
    rng = np.random.default_rng(5)
    th0, thd0, _ = random_state(rng, 0.3)
    q0 = fb.robot.q_pin(th0)
    v0 = fb.robot.v_pin(thd0, rng.uniform(-1, 1, 6))
    zero = np.zeros(19)

    def split(x):
        q = x[:26].copy()
        q[3:7] /= np.linalg.norm(q[3:7])
        return q, x[26:]

    def rhs(_t, x):
        q, v = split(x)
        a = fb.forward_dynamics(q, v, zero, friction=False)
        # configuration rate: position rate = R v_lin, quaternion rate = 1/2 quat (x) omega
        R = pin.Quaternion(q[6], *q[3:6]).toRotationMatrix()
        qx, qy, qz, qw = q[3:7]
        wx, wy, wz = v[3:6]
        dquat = 0.5 * np.array([qw * wx + qy * wz - qz * wy, qw * wy + qz * wx - qx * wz,
                                qw * wz + qx * wy - qy * wx, -qx * wx - qy * wy - qz * wz])
        dq = np.concatenate([R @ v[:3], dquat, v[6:]])
        return np.concatenate([dq, a])

    def energy(x, kinetic=False):
        ke, pe = fb.energy_j(*split(x))
        return ke if kinetic else ke + pe

    drift, ke_range = _energy_drift(rhs, np.concatenate([q0, v0]), energy)
    # free fall: ~ m g^2 t^2 / 2 = 3 kJ of potential energy turns kinetic in 1 s
    assert ke_range > 1000
    assert drift < 1e-6 * ke_range


def _mujoco_inverse(mjm, mjd, fb, q, v, a):
    """MuJoCo's inverse dynamics for a Pinocchio (q, v, a) of the floating model; returns
    the generalized force in Pinocchio's convention (base force/torque in the pelvis frame)."""
    R = pin.Quaternion(q[6], *q[3:6]).toRotationMatrix()
    qpos = np.zeros(mjm.nq)
    qvel = np.zeros(mjm.nv)
    qacc = np.zeros(mjm.nv)
    qpos[:3] = q[:3]
    qpos[3:7] = [q[6], q[3], q[4], q[5]]  # MuJoCo quaternions are (w, x, y, z)
    # free joint velocity in MuJoCo: world-frame linear velocity of the body origin, local
    # angular velocity; Pinocchio: both local.  Linear acceleration: d/dt of the world
    # velocity = R (a_lin + w x v_lin).
    qvel[:3] = R @ v[:3]
    qvel[3:6] = v[3:6]
    qacc[:3] = R @ (a[:3] + np.cross(v[3:6], v[:3]))
    qacc[3:6] = a[3:6]
    names = fb.robot.desc.joints
    for k, spec in enumerate(names):
        jid = mujoco.mj_name2id(mjm, mujoco.mjtObj.mjOBJ_JOINT, spec.name)
        qpos[mjm.jnt_qposadr[jid]] = q[fb.q_index[k]]
        qvel[mjm.jnt_dofadr[jid]] = v[fb.v_index[k]]
        qacc[mjm.jnt_dofadr[jid]] = a[fb.v_index[k]]
    mjd.qpos[:], mjd.qvel[:], mjd.qacc[:] = qpos, qvel, qacc
    mujoco.mj_inverse(mjm, mjd)
    f = mjd.qfrc_inverse.copy()
    out = np.zeros(fb.model.nv)
    out[:3] = R.T @ f[:3]  # power: f_mj . v_mj = f_pin . v_pin
    out[3:6] = f[3:6]
    for k, spec in enumerate(names):
        jid = mujoco.mj_name2id(mjm, mujoco.mjtObj.mjOBJ_JOINT, spec.name)
        out[fb.v_index[k]] = f[mjm.jnt_dofadr[jid]]
    return out


def test_inverse_dynamics_matches_mujoco_with_armature():
    mjm = mujoco.MjModel.from_xml_string(mjcf_text())
    # rigid-body terms only: no contacts, joint limits, dof friction, springs or dampers
    mjm.opt.disableflags |= (mujoco.mjtDisableBit.mjDSBL_CONTACT
                             | mujoco.mjtDisableBit.mjDSBL_LIMIT
                             | mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
                             | mujoco.mjtDisableBit.mjDSBL_SPRING
                             | mujoco.mjtDisableBit.mjDSBL_DAMPER)
    mjd = mujoco.MjData(mjm)
    fb = FloatingBaseDynamics()
    rng = np.random.default_rng(6)
    worst = 0.0
    for _ in range(10):
        th, thd, thdd = random_state(rng)
        quat = rng.normal(size=4)
        base = pin.XYZQUATToSE3(np.concatenate([rng.normal(size=3), quat / np.linalg.norm(quat)]))
        q = fb.robot.q_pin(th, base)
        v = fb.robot.v_pin(thd, rng.uniform(-1, 1, 6))
        a = fb.robot.v_pin(thdd, rng.uniform(-3, 3, 6))
        tau_pin = fb.inverse_dynamics(q, v, a)  # armature included (Pinocchio >= 3)
        tau_mj = _mujoco_inverse(mjm, mjd, fb, q, v, a)
        worst = max(worst, np.abs(tau_pin - tau_mj).max())
        # armature really matters here: without it the knee torque differs by n J_m G^2 a
        k = fb.v_index[Joint.RIGHT_KNEE_PITCH.index]
        assert abs(fb.armature[Joint.RIGHT_KNEE_PITCH.index] * a[k]) > 1e-3
    # MJCF stores numbers with 12 significant digits: ~1e-10 relative on ~1e3 N m torques
    assert worst < 1e-6
