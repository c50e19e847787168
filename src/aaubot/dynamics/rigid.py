"""Rigid-body dynamics of AAU-BOT1 (seed 5.5, eq. 5.13-5.28) through Pinocchio.

Two formulations, both speaking the seed's 19-vectors (order 1..19, seed sign):

* :class:`PinnedToeDynamics` -- the seed's model: in SSP-R (SSP-L) the right (left) toe is
  pinned to the ground and the robot is a fixed-base tree of 19 revolute joints growing from
  it (the chain of Tables 5.6/5.7: toe 1 -> foot -> ankle 2, 3 -> knee 4 -> hip 5, 6, 7 ->
  pelvis -> the other leg, the waist and the arms).  The Pinocchio model is built by
  *re-rooting* the URDF tree at the support toe link (:func:`reroot_at_body`): every joint
  on the path from the toe to the pelvis is reversed (its axis negated, so the joint value
  stays the seed angle), the rest keep their orientation.  World frame = the support toe
  link frame (on the ground at the toe joint axis, seed 2.1).
* :class:`FloatingBaseDynamics` -- the same robot with a free-flyer on the pelvis (the
  virtual robot's model; no contact here, contacts are added by the callers).

Both carry the reflected rotor inertia n J_m G^2 of every actuated joint as Pinocchio
armature (deviation D1; Pinocchio 3+ includes it in CRBA, RNEA and ABA), the toe springs
(eq. 5.17 with the energy k/2 theta^2, SEED-NOTES) and the viscous joint friction
diag(mu) theta' of eq. 5.26 with mu = n mu_m G^2 (App. A.1, D9).

Equation of motion (eq. 5.25-5.28)::

    tau_M - tau_F(theta') + tau_spring(theta, theta') = M(theta) theta'' + V(theta, theta')
                                                        + G(theta)
    theta'' = M^-1 (tau_M - tau_F + tau_spring - V - G)                      (5.28)

``V`` is the Coriolis/centrifugal vector C(theta, theta') theta', ``G`` the gravity torque;
the toe spring is kept out of ``G`` (the seed puts it in E_pot, eq. 5.17) and returned by
:meth:`toe_spring_torque_nm`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
import pinocchio as pin

from aaubot.errors import ConfigError
from aaubot.kinematics.model import RobotModel, check_side, default_model
from aaubot.robot.description import GRAVITY_M_S2, RobotDescription, default_description
from aaubot.robot.joints import ACTUATED, JOINT_NAMES, N_JOINTS, TOES, Joint

SIDES = ("right", "left")


def _joint_axis_local(model: pin.Model, jid: int) -> np.ndarray:
    """Motion subspace (6,) of a 1-DoF joint in its own frame (at the neutral pose)."""
    data = model.createData()
    q = pin.neutral(model)
    pin.computeJointJacobians(model, data, q)
    J = pin.getJointJacobian(model, data, jid, pin.ReferenceFrame.LOCAL)
    return J[:, model.joints[jid].idx_v].copy()


def _revolute(axis: np.ndarray) -> pin.JointModel:
    axis = np.asarray(axis, float)
    for k, jm in enumerate((pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ)):
        e = np.zeros(3)
        e[k] = 1.0
        if np.allclose(axis, e, atol=1e-12):
            return jm()
    return pin.JointModelRevoluteUnaligned(axis)


@dataclass(frozen=True)
class RerootedModel:
    """A fixed-base model re-rooted at one body of a floating-base model.

    ``body_transform[j_old]`` is the SE3 from the new joint frame carrying old body j_old
    to that body's old joint frame (identity for bodies whose joint kept its direction)."""

    model: pin.Model
    new_joint_of_body: dict[int, int]
    body_transform: dict[int, pin.SE3]
    reversed_joints: tuple[str, ...]
    root_inertia: pin.Inertia  # the welded root body (part of the ground now), world frame


def reroot_at_body(fmodel: pin.Model, root_joint_name: str) -> RerootedModel:
    """Re-root the tree of a free-flyer model at the body carried by ``root_joint_name``;
    that body is welded to the world with its joint frame as the world frame.

    Every original 1-DoF joint becomes one joint of the new model with the same name and
    value: joints on the path from the new root towards the old root are reversed (joint
    frame at the old child's frame, axis negated, the old parent's inertia and frames moved
    through the inverse joint placement)."""
    if fmodel.joints[1].shortname() != "JointModelFreeFlyer":
        raise ConfigError("reroot_at_body expects a free-flyer model (joint 1 = free flyer)")
    root = int(fmodel.getJointId(root_joint_name))
    if root >= fmodel.njoints:
        raise ConfigError(f"no joint {root_joint_name!r} in the model")
    children: dict[int, list[int]] = {i: [] for i in range(fmodel.njoints)}
    for i in range(2, fmodel.njoints):
        children[int(fmodel.parents[i])].append(i)
    new = pin.Model()
    new.name = f"{fmodel.name}_rooted_at_{root_joint_name}"
    new.gravity = fmodel.gravity
    new_joint_of_body = {root: 0}
    F = {root: pin.SE3.Identity()}
    reversed_names: list[str] = []
    visited = {root}

    def visit(b: int) -> None:
        # depth-first (preorder), so that each subtree occupies contiguous v indices, as
        # Pinocchio's algorithms require
        jb, Fb = new_joint_of_body[b], F[b]
        # forward edges: b's children in the old tree
        for c in children[b]:
            if c in visited:
                continue
            S = _joint_axis_local(fmodel, c)
            jid = new.addJoint(jb, _revolute(S[3:]), Fb * fmodel.jointPlacements[c],
                               fmodel.names[c])
            new.appendBodyToJoint(jid, fmodel.inertias[c], pin.SE3.Identity())
            new.addJointFrame(jid)
            new_joint_of_body[c], F[c] = jid, pin.SE3.Identity()
            visited.add(c)
            visit(c)
        # reverse edge: towards b's old parent p (not past the free flyer)
        p = int(fmodel.parents[b])
        if b != 1 and p not in visited:
            S = _joint_axis_local(fmodel, b)
            jid = new.addJoint(jb, _revolute(-S[3:]), Fb, fmodel.names[b])
            Fp = fmodel.jointPlacements[b].inverse()
            new.appendBodyToJoint(jid, fmodel.inertias[p].se3Action(Fp), pin.SE3.Identity())
            new.addJointFrame(jid)
            new_joint_of_body[p], F[p] = jid, Fp
            reversed_names.append(fmodel.names[b])
            visited.add(p)
            visit(p)

    visit(root)
    # frames: every body and operational frame of the old model
    for f in fmodel.frames:
        if f.type not in (pin.FrameType.BODY, pin.FrameType.OP_FRAME):
            continue
        pj = int(f.parentJoint)
        if pj not in new_joint_of_body:
            continue
        new.addFrame(pin.Frame(f.name, new_joint_of_body[pj], 0, F[pj] * f.placement, f.type))
    return RerootedModel(new, new_joint_of_body, F, tuple(reversed_names),
                         pin.Inertia(fmodel.inertias[root]))


class _SeedOrderedDynamics:
    """Shared seed-order plumbing for a Pinocchio model whose joints are named as the
    seed joints (joint value = seed angle)."""

    model: pin.Model
    data: pin.Data
    desc: RobotDescription

    def _setup_seed_maps(self, n_base_v: int) -> None:
        m = self.model
        ids = [int(m.getJointId(n)) for n in JOINT_NAMES]
        if any(i >= m.njoints for i in ids):
            raise ConfigError("model lacks some seed joints")
        self.q_index = np.array([m.joints[i].idx_q for i in ids])
        self.v_index = np.array([m.joints[i].idx_v for i in ids])
        self.n_base_v = n_base_v
        for spec in self.desc.joints:
            m.armature[self.v_index[spec.joint.index]] = spec.reflected_rotor_inertia_kg_m2
        self.armature = np.array([s.reflected_rotor_inertia_kg_m2 for s in self.desc.joints])
        self.viscous_nms = np.array([s.viscous_friction_nms for s in self.desc.joints])
        self.toe_stiffness = np.zeros(N_JOINTS)
        self.toe_damping = np.zeros(N_JOINTS)
        for t in TOES:
            self.toe_stiffness[t.index] = self.desc.toe_spring_stiffness_nm_per_rad
            self.toe_damping[t.index] = self.desc.toe_spring_damping_nms_per_rad
        self.actuated_index = np.array([j.index for j in ACTUATED])

    def set_armature(self, enabled: bool) -> None:
        """Switch the reflected rotor inertia (armature) on or off in place."""
        self.model.armature[self.v_index] = self.armature if enabled else 0.0

    def toe_spring_torque_nm(self, theta: np.ndarray, theta_dot: np.ndarray | None = None
                             ) -> np.ndarray:
        """Passive toe torque -k theta - c theta' on joints 1 and 14 (eq. 5.17, D8)."""
        t = -self.toe_stiffness * np.asarray(theta, float)
        if theta_dot is not None:
            t = t - self.toe_damping * np.asarray(theta_dot, float)
        return t

    def friction_torque_nm(self, theta_dot: np.ndarray) -> np.ndarray:
        """Viscous joint friction tau_F = diag(mu) theta' (eq. 5.26; mu = n mu_m G^2, D9)."""
        return self.viscous_nms * np.asarray(theta_dot, float)


class PinnedToeDynamics(_SeedOrderedDynamics):
    """The seed's SSP model (5.5.1): support toe pinned to the ground, 19 DoF.

    ``support`` is "right" (SSP-R) or "left" (SSP-L).  The configuration is the seed
    19-vector theta; Pinocchio's q/v are permutations of it (``q_index``)."""

    def __init__(self, support: str = "right", desc: RobotDescription | None = None,
                 armature: bool = True):
        self.support = check_side(support)
        self.desc = desc or default_description()
        self.robot = RobotModel(self.desc) if desc is not None else default_model()
        rr = reroot_at_body(self.robot.model, f"{support}_toe")
        self.rerooted = rr
        self.model = rr.model
        self.model.gravity.linear = np.array([0.0, 0.0, -GRAVITY_M_S2])
        self._setup_seed_maps(0)
        self.set_armature(armature)
        self.data = self.model.createData()

    # --- conversion ---------------------------------------------------------------------
    def q(self, theta: np.ndarray) -> np.ndarray:
        theta = np.asarray(theta, float)
        if theta.shape != (N_JOINTS,):
            raise ConfigError(f"expected {N_JOINTS} joint angles, got shape {theta.shape}")
        q = np.zeros(self.model.nq)
        q[self.q_index] = theta
        return q

    def v(self, theta_dot: np.ndarray) -> np.ndarray:
        v = np.zeros(self.model.nv)
        v[self.v_index] = np.asarray(theta_dot, float)
        return v

    def seed(self, x_pin: np.ndarray) -> np.ndarray:
        return np.asarray(x_pin)[self.v_index].copy()

    def _mat(self, M: np.ndarray) -> np.ndarray:
        return M[np.ix_(self.v_index, self.v_index)]

    # --- eq. 5.25 terms -----------------------------------------------------------------
    def mass_matrix(self, theta: np.ndarray) -> np.ndarray:
        """M(theta) (19 x 19, seed order), armature included (eq. 5.25)."""
        M = pin.crba(self.model, self.data, self.q(theta))
        M = np.triu(M) + np.triu(M, 1).T
        return self._mat(M)

    def coriolis_nm(self, theta: np.ndarray, theta_dot: np.ndarray) -> np.ndarray:
        """V(theta, theta') = C(theta, theta') theta' (eq. 5.25)."""
        q, v = self.q(theta), self.v(theta_dot)
        h = pin.nonLinearEffects(self.model, self.data, q, v)
        g = pin.computeGeneralizedGravity(self.model, self.data, q)
        return self.seed(h - g)

    def gravity_nm(self, theta: np.ndarray) -> np.ndarray:
        """G(theta): gravity torques (eq. 5.25, 5.20)."""
        return self.seed(pin.computeGeneralizedGravity(self.model, self.data, self.q(theta)))

    def inverse_dynamics_nm(self, theta, theta_dot, theta_ddot) -> np.ndarray:
        """tau = M theta'' + V + G (eq. 5.25, RNEA); springs and friction not included."""
        return self.seed(pin.rnea(self.model, self.data, self.q(theta), self.v(theta_dot),
                                  self.v(theta_ddot)))

    def applied_torque_nm(self, theta, theta_dot, tau_motor_nm, friction: bool = True,
                          springs: bool = True) -> np.ndarray:
        """tau_M - tau_F + tau_spring: everything but M, V, G on the joints.

        ``friction=False`` removes every dissipative term (joint friction and toe dampers),
        ``springs=False`` the toe springs."""
        tau = np.array(tau_motor_nm, dtype=float)
        if tau.shape != (N_JOINTS,):
            raise ConfigError(f"expected {N_JOINTS} joint torques (seed order; zero on the "
                              f"toes), got shape {tau.shape}")
        if friction:
            tau = tau - self.friction_torque_nm(theta_dot)
        if springs:  # the toe dampers are friction too: off with ``friction=False``
            tau = tau + self.toe_spring_torque_nm(theta, theta_dot if friction else None)
        return tau

    def forward_dynamics(self, theta, theta_dot, tau_motor_nm, friction: bool = True,
                         springs: bool = True) -> np.ndarray:
        """theta'' of eq. 5.28 by ABA (Pinocchio)."""
        tau = self.applied_torque_nm(theta, theta_dot, tau_motor_nm, friction, springs)
        return self.seed(pin.aba(self.model, self.data, self.q(theta), self.v(theta_dot),
                                 self.v(tau)))

    def energy_j(self, theta, theta_dot, springs: bool = True) -> tuple[float, float]:
        """(kinetic incl. rotors, potential incl. toe springs) in J (eq. 5.16-5.17)."""
        q, v = self.q(theta), self.v(theta_dot)
        M = pin.crba(self.model, self.data, q)
        M = np.triu(M) + np.triu(M, 1).T
        ke = 0.5 * float(v @ M @ v)
        pe = float(pin.computePotentialEnergy(self.model, self.data, q))
        if springs:
            pe += 0.5 * float(self.toe_stiffness @ np.asarray(theta, float) ** 2)
        return ke, pe

    # --- kinematics needed by the DSP blend and the checks --------------------------------
    def frame_placement(self, theta, frame: str) -> pin.SE3:
        q = self.q(theta)
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.model.getFrameId(frame)].copy()

    def ground_wrench(self, theta, theta_dot, theta_ddot) -> tuple[np.ndarray, np.ndarray]:
        """(F, M_O): the wrench the ground must apply to the robot for this motion, world
        axes, moment about the world origin (the pinned toe) -- the seed eq. 2.6 sum."""
        q, v, a = self.q(theta), self.v(theta_dot), self.v(theta_ddot)
        m = self.model
        dhg = pin.computeCentroidalMomentumTimeVariation(m, self.data, q, v, a)
        c = self.data.com[0].copy()
        mass = float(self.data.mass[0])
        f = dhg.linear - mass * m.gravity.linear
        n = dhg.angular + np.cross(c, f)
        # the welded toe link (at rest) still weighs on the ground
        toe = self.rerooted.root_inertia
        f_toe = -toe.mass * m.gravity.linear
        return f + f_toe, n + np.cross(toe.lever, f_toe)


class FloatingBaseDynamics(_SeedOrderedDynamics):
    """Free-flyer pelvis + 19 joints (nv = 25), the model of the virtual robot."""

    def __init__(self, desc: RobotDescription | None = None, armature: bool = True):
        self.desc = desc or default_description()
        self.robot = RobotModel(self.desc)
        self.model = self.robot.model
        self._setup_seed_maps(6)
        self.set_armature(armature)
        self.data = self.model.createData()

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) (25 x 25, Pinocchio order), armature included."""
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T

    def nonlinear_effects(self, q, v) -> np.ndarray:
        return pin.nonLinearEffects(self.model, self.data, q, v).copy()

    def gravity(self, q) -> np.ndarray:
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def inverse_dynamics(self, q, v, a) -> np.ndarray:
        return pin.rnea(self.model, self.data, q, v, a).copy()

    def joint_torque_vector(self, theta, theta_dot, tau_motor_nm, friction=True,
                            springs=True) -> np.ndarray:
        """Pinocchio-order generalized force from seed-order joint torques (base: 0)."""
        tau = np.asarray(tau_motor_nm, float).copy()
        if friction:
            tau -= self.friction_torque_nm(theta_dot)
        if springs:  # the toe dampers are friction too: off with ``friction=False``
            tau += self.toe_spring_torque_nm(theta, theta_dot if friction else None)
        out = np.zeros(self.model.nv)
        out[self.v_index] = tau
        return out

    def forward_dynamics(self, q, v, tau_motor_nm, friction=True, springs=True,
                         fext=None) -> np.ndarray:
        """Acceleration (nv) by ABA; joint torques in seed order."""
        theta, theta_dot = q[self.q_index], v[self.v_index]
        tau = self.joint_torque_vector(theta, theta_dot, tau_motor_nm, friction, springs)
        if fext is None:
            return pin.aba(self.model, self.data, q, v, tau).copy()
        return pin.aba(self.model, self.data, q, v, tau, fext).copy()

    def energy_j(self, q, v, springs=True) -> tuple[float, float]:
        M = self.mass_matrix(q)
        ke = 0.5 * float(v @ M @ v)
        pe = float(pin.computePotentialEnergy(self.model, self.data, q))
        if springs:
            pe += 0.5 * float(self.toe_stiffness @ q[self.q_index] ** 2)
        return ke, pe


@cache
def pinned_toe_dynamics(support: str = "right") -> PinnedToeDynamics:
    """Shared default-description model (do not use its data concurrently)."""
    return PinnedToeDynamics(support)


__all__ = ["FloatingBaseDynamics", "Joint", "PinnedToeDynamics", "RerootedModel",
           "pinned_toe_dynamics", "reroot_at_body"]
