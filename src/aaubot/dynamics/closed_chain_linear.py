"""Double support with both feet flat: the closed chain and its linear model (deviation KA1).

The seed models DSP by blending the two SSP models (eq. 5.31-5.33, :mod:`aaubot.dynamics.dsp`);
each of them leaves the other foot free.  Here both feet stand flat:

* the tree is the SSP model of the ``root`` side (:class:`PinnedToeDynamics`, world = the
  root toe link on the ground);
* 8 constraints hold the chain: the root toe joint and the front toe joint locked
  (``theta_toe = 0``: foot and toe plate flat on the floor) and the front foot's sole frame
  fixed 6-D (its spatial velocity, LOCAL frame, is zero).  19 - 8 = 11 degrees of freedom.

Constrained dynamics (Lagrange multipliers lambda, 8)::

    M theta'' + V + G + D theta' = S^T u + J_c^T lambda,     J_c theta'' + gamma = 0

with D = diag(mu) the viscous friction (eq. 5.26, D9), S the 17 actuated joints, lambda the
ground's wrench on the front sole frame (force, moment; LOCAL axes) and the two toe locks'
torques.

**Equilibria.**  At rest every front wrench w gives an equilibrium with the actuator torque

    u_0 = [G(theta_0) - J_f(theta_0)^T w]_actuated                         (static torque)

(the toe rows are taken by the toe locks; the root foot's wrench is whatever the rest needs):
the double support is over-actuated and w is the load split, a design choice.
:meth:`FlatFeetChain.load_split_wrench` builds w from a vertical load share and a CoP.

**Linear model** about (theta_0, 0, u_0, w): with N (19 x 11) an orthonormal basis of
ker J_c(theta_0) and theta = theta_0 + N xi (first order), projecting the equation of motion
on N removes the multipliers::

    N^T M N xi'' + N^T D N xi' + N^T K N xi = N^T S^T du
    K = d/dtheta [G(theta) - J_f(theta)^T w]   (w fixed in the sole frame)

K is Pinocchio's static-torque derivative (``computeStaticTorqueDerivatives``) with w as an
external force on the foot: the gravity stiffness plus the geometric stiffness of the load
turning with the foot.  A projection with N^T kills J_c^T dlambda for any dlambda, and the
choice of frame for w only adds terms in range(J_c^T), so the result does not depend on it.
:func:`linearize_flat_feet_fd` is the check: central differences of the constrained forward
dynamics (KKT system) along the columns of N.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.linalg import null_space

from aaubot.dynamics.linear import SAMPLE_TIME_S, zoh
from aaubot.dynamics.rigid import PinnedToeDynamics
from aaubot.errors import ConfigError
from aaubot.kinematics.model import check_side
from aaubot.robot.joints import ACTUATED, N_JOINTS, Joint

N_CONSTRAINTS = 8
N_DOF = N_JOINTS - N_CONSTRAINTS
ACT_INDEX = np.array([j.index for j in ACTUATED])


@dataclass(frozen=True)
class FlatFeetLinearModel:
    """Reduced linear model xi'' = ... of the flat-feet double support (module docstring).

    State x = (xi, xi') (22), input du = u - u_0 on the 17 actuated joints, theta = theta_0
    + N xi.  ``A``, ``B`` continuous, ``Ad``, ``Bd`` zero-order hold at ``sample_time_s``."""

    A: np.ndarray  # (22, 22)
    B: np.ndarray  # (22, 17)
    Ad: np.ndarray
    Bd: np.ndarray
    N: np.ndarray  # (19, 11) orthonormal basis of the admissible joint motions
    theta0_rad: np.ndarray  # (19,)
    u0_nm: np.ndarray  # (17,) static torque on the actuated joints
    front_wrench: np.ndarray  # (6,) ground on the front sole frame, LOCAL axes
    sample_time_s: float
    root: str

    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)

    def unstable_modes(self, tol: float = 1e-9) -> int:
        return int(np.sum(self.poles().real > tol))


class FlatFeetChain:
    """Both feet flat on the floor (module docstring).  ``root``: whose toe link is the tree
    root; the other foot is the ``front`` one (the name only says which is constrained)."""

    def __init__(self, root: str = "left"):
        self.root = check_side(root)
        self.front = "right" if self.root == "left" else "left"
        self.dyn = PinnedToeDynamics(self.root)
        m = self.dyn.model
        self.frame_id = int(m.getFrameId(f"{self.front}_sole"))
        if self.frame_id >= len(m.frames):
            raise ConfigError(f"no frame {self.front}_sole in the {self.root}-rooted model")
        self.toe_index = np.array([Joint.RIGHT_TOE.index, Joint.LEFT_TOE.index])
        self._S = np.zeros((len(ACT_INDEX), N_JOINTS))
        self._S[np.arange(len(ACT_INDEX)), ACT_INDEX] = 1.0
        desc = self.dyn.desc
        self.mass_kg = desc.total_mass_kg
        f = desc.foot
        # centre of the contact area (sole + toe plate) in the sole frame (at the toe joint)
        self.contact_centre_in_sole_m = np.array([(f.heel_x_m - f.toe_joint_m[0]
                                                   + f.toe_length_m) / 2, 0.0, 0.0])

    # --- kinematics -----------------------------------------------------------------------
    def _fk(self, theta, theta_dot=None):
        d = self.dyn
        q = d.q(theta)
        v = d.v(np.zeros(N_JOINTS) if theta_dot is None else theta_dot)
        pin.forwardKinematics(d.model, d.data, q, v, np.zeros(d.model.nv))
        pin.updateFramePlacements(d.model, d.data)
        return q

    def front_jacobian(self, theta) -> np.ndarray:
        """6 x 19 (seed order) LOCAL Jacobian of the front sole frame."""
        d = self.dyn
        q = d.q(theta)
        J = pin.computeFrameJacobian(d.model, d.data, q, self.frame_id, pin.ReferenceFrame.LOCAL)
        return J[:, d.v_index]

    def constraint(self, theta, theta_dot) -> tuple[np.ndarray, np.ndarray]:
        """(J_c (8 x 19), gamma (8,)): rows 0-5 the front sole frame (LOCAL spatial
        acceleration J theta'' + gamma), rows 6-7 the two toe locks."""
        d = self.dyn
        self._fk(theta, theta_dot)
        gamma6 = pin.getFrameAcceleration(d.model, d.data, self.frame_id,
                                          pin.ReferenceFrame.LOCAL).vector.copy()
        Jc = np.zeros((N_CONSTRAINTS, N_JOINTS))
        Jc[:6] = self.front_jacobian(theta)
        Jc[6, self.toe_index[0]] = 1.0
        Jc[7, self.toe_index[1]] = 1.0
        return Jc, np.concatenate([gamma6, np.zeros(2)])

    def admissible_basis(self, theta) -> np.ndarray:
        """Orthonormal basis N (19 x 11) of ker J_c(theta)."""
        Jc, _ = self.constraint(theta, np.zeros(N_JOINTS))
        N = null_space(Jc)
        if N.shape[1] != N_DOF:
            raise ConfigError(f"flat-feet constraint has rank {N_JOINTS - N.shape[1]}, not "
                              f"{N_CONSTRAINTS} (singular pose: straight knees?)")
        return N

    def sole_placement(self, theta, side: str) -> pin.SE3:
        return self.dyn.frame_placement(theta, f"{check_side(side)}_sole")

    def com_m(self, theta) -> np.ndarray:
        d = self.dyn
        return pin.centerOfMass(d.model, d.data, d.q(theta)).copy()

    # --- statics --------------------------------------------------------------------------
    def load_split_wrench(self, theta, front_share: float) -> np.ndarray:
        """Front sole wrench (6, LOCAL) for a static stance in which the front foot carries
        ``front_share`` of the weight, vertically, and both feet's CoPs sit at their contact
        centres moved by one common offset that puts the total CoP under the model's CoM."""
        if not 0.0 <= front_share <= 1.0:
            raise ConfigError(f"front load share must lie in [0, 1], got {front_share!r}")
        pf, pr = self.sole_placement(theta, self.front), self.sole_placement(theta, self.root)
        cf = pf.act(self.contact_centre_in_sole_m)
        cr = pr.act(self.contact_centre_in_sole_m)
        com = self.com_m(theta)
        d = com[:2] - (front_share * cf[:2] + (1 - front_share) * cr[:2])
        cop = np.array([cf[0] + d[0], cf[1] + d[1], pf.translation[2]])
        fw = np.array([0.0, 0.0, front_share * self.mass_kg * -self.dyn.model.gravity.linear[2]])
        mw = np.cross(cop - pf.translation, fw)
        R = pf.rotation
        return np.concatenate([R.T @ fw, R.T @ mw])

    def motion_split_wrench(self, theta, theta_dot, theta_ddot, front_share: float
                            ) -> np.ndarray:
        """Front sole wrench (6, LOCAL) for a *moving* double support (KA5): the total
        ground wrench (F, M_O) the motion needs (Newton-Euler, :meth:`PinnedToeDynamics.
        ground_wrench`) has its ZMP p on the sole plane (M_O = p x F + M_p, M_p vertical);
        the front foot takes ``front_share`` of F at its contact centre moved by the common
        offset d = p - (s c_f + (1 - s) c_r), and ``front_share`` of M_p.  At rest this is
        :meth:`load_split_wrench`."""
        if not 0.0 <= front_share <= 1.0:
            raise ConfigError(f"front load share must lie in [0, 1], got {front_share!r}")
        s = float(front_share)
        F, M = self.dyn.ground_wrench(theta, theta_dot, theta_ddot)
        pf, pr = self.sole_placement(theta, self.front), self.sole_placement(theta, self.root)
        cf = pf.act(self.contact_centre_in_sole_m)
        cr = pr.act(self.contact_centre_in_sole_m)
        z = pf.translation[2]
        if F[2] <= 1e-6:
            raise ConfigError(f"motion needs a floor pull (F_z = {F[2]:.3g} N): no split")
        p = np.array([(z * F[0] - M[1]) / F[2], (M[0] + z * F[1]) / F[2], z])
        Mp = M - np.cross(p, F)
        d = p - (s * cf + (1 - s) * cr)
        d[2] = 0.0
        ff = s * F
        mf = np.cross(cf + d - pf.translation, ff) + s * Mp
        R = pf.rotation
        return np.concatenate([R.T @ ff, R.T @ mf])

    def motion_torque_nm(self, theta, theta_dot, theta_ddot, front_wrench,
                         friction: bool = True) -> np.ndarray:
        """u (17,) = [M theta'' + V + G + D theta' - J_f^T w]_actuated: the torque that
        makes an admissible motion (J_c theta'' + gamma = 0) with the front sole wrench w
        (KA5; the toe rows are the locks').  ``friction`` adds the viscous D theta'
        (eq. 5.26)."""
        d = self.dyn
        tau = d.inverse_dynamics_nm(theta, theta_dot, theta_ddot)
        if friction:
            tau = tau + d.friction_torque_nm(theta_dot)
        tau = tau - self.front_jacobian(theta).T @ np.asarray(front_wrench, float)
        return tau[ACT_INDEX]

    def static_torque_nm(self, theta, front_wrench) -> np.ndarray:
        """u_0 (17,) = [G - J_f^T w]_actuated (module docstring)."""
        d = self.dyn
        tau = d.gravity_nm(theta) - self.front_jacobian(theta).T @ np.asarray(front_wrench)
        return tau[ACT_INDEX]

    def _fext(self, front_wrench) -> list:
        """The front wrench as Pinocchio external forces (joint-local, one per joint)."""
        m = self.dyn.model
        fr = m.frames[self.frame_id]
        fext = [pin.Force.Zero() for _ in range(m.njoints)]
        fext[int(fr.parentJoint)] = fr.placement.act(pin.Force(np.asarray(front_wrench, float)))
        return fext

    def static_stiffness(self, theta, front_wrench) -> np.ndarray:
        """K (19 x 19, seed order) = d/dtheta [G - J_f^T w] with w fixed in the sole frame."""
        d = self.dyn
        dtau = pin.computeStaticTorqueDerivatives(d.model, d.data, d.q(theta),
                                                  self._fext(front_wrench))
        return dtau[np.ix_(d.v_index, d.v_index)]

    def wrench_sensitivity(self, theta) -> np.ndarray:
        """d lambda / d u (8 x 17) at rest: lambda = -(J_c M^-1 J_c^T)^-1 (gamma + J_c M^-1
        (S^T u - h)) from the KKT system.  A torque change in ker(N^T S^T) moves no joint and
        changes only lambda (the internal forces of the closed chain)."""
        M = self.dyn.mass_matrix(theta)
        Jc, _ = self.constraint(theta, np.zeros(N_JOINTS))
        MiJt = np.linalg.solve(M, Jc.T)
        return -np.linalg.solve(Jc @ MiJt, MiJt.T @ self._S.T)

    def share_filter(self, theta, front_share: float) -> np.ndarray:
        """P (17 x 17): a torque change du -> P du with the same motion (the same
        generalized force N^T S^T du) whose change of the ground wrench is split between
        the feet by the load share: at rest the front sole's wrench changes by
        ``front_share`` times the change of the total ground wrench (the centroidal
        momentum rate A_g theta'', about the CoM, world axes), the root foot takes the rest.

        With K_d a basis of ker(N^T S^T) (the 6 torque directions that move nothing), W_f
        the front rows of :meth:`wrench_sensitivity`, X the sole-to-CoM wrench transform and
        G = A_g N (N^T M N)^-1 N^T S^T:  P = I + K_d (X W_f K_d)^-1 (s G - X W_f)."""
        d = self.dyn
        q = d.q(theta)
        N = self.admissible_basis(theta)
        M = d.mass_matrix(theta)
        Ag = pin.computeCentroidalMap(d.model, d.data, q)[:, d.v_index]
        c = d.data.com[0].copy()
        G = Ag @ N @ np.linalg.solve(N.T @ M @ N, N.T @ self._S.T)
        pf = self.sole_placement(theta, self.front)
        R, p = pf.rotation, pf.translation
        X = np.zeros((6, 6))
        X[:3, :3] = R
        X[3:, 3:] = R
        X[3:, :3] = pin.skew(p - c) @ R
        Wf = self.wrench_sensitivity(theta)[:6]
        Kd = null_space(N.T @ self._S.T)
        return np.eye(len(ACT_INDEX)) + Kd @ np.linalg.solve(X @ Wf @ Kd,
                                                             front_share * G - X @ Wf)

    def wrench_map(self, theta) -> np.ndarray:
        """(17 x 6) torques that change the front sole wrench by dw (LOCAL) and move
        nothing: K_d (W_f K_d)^-1, K_d a basis of ker(N^T S^T)."""
        N = self.admissible_basis(theta)
        Kd = null_space(N.T @ self._S.T)
        return Kd @ np.linalg.inv(self.wrench_sensitivity(theta)[:6] @ Kd)

    # --- dynamics -------------------------------------------------------------------------
    def forward_dynamics(self, theta, theta_dot, u_nm) -> tuple[np.ndarray, np.ndarray]:
        """(theta'' (19,), lambda (8,)) of the constrained system (KKT), viscous friction
        included, toe springs irrelevant (the toes are locked)."""
        d = self.dyn
        tau = np.zeros(N_JOINTS)
        tau[ACT_INDEX] = u_nm
        tau -= d.friction_torque_nm(theta_dot)
        M = d.mass_matrix(theta)
        h = d.coriolis_nm(theta, theta_dot) + d.gravity_nm(theta)
        Jc, gamma = self.constraint(theta, theta_dot)
        n, c = N_JOINTS, N_CONSTRAINTS
        K = np.zeros((n + c, n + c))
        K[:n, :n], K[:n, n:], K[n:, :n] = M, -Jc.T, Jc
        sol = np.linalg.solve(K, np.concatenate([tau - h, -gamma]))
        return sol[:n], sol[n:]


def _finish(A, B, N, theta0, u0, w, Ts, root) -> FlatFeetLinearModel:
    if not Ts > 0:
        raise ConfigError(f"sample time must be > 0 s, got {Ts!r}")
    Ad, Bd = zoh(A, B, Ts)
    return FlatFeetLinearModel(A, B, Ad, Bd, N, np.asarray(theta0, float).copy(), u0, w,
                               float(Ts), root)


def _check_point(chain: FlatFeetChain, theta0, front_wrench):
    theta0 = np.asarray(theta0, float)
    if theta0.shape != (N_JOINTS,):
        raise ConfigError(f"operating point needs {N_JOINTS} angles, got {theta0.shape}")
    if np.any(np.abs(theta0[chain.toe_index]) > 1e-9):
        raise ConfigError("flat-feet model: the toe angles of the operating point must be 0")
    w = np.asarray(front_wrench, float)
    if w.shape != (6,):
        raise ConfigError(f"front wrench must have 6 entries, got {w.shape}")
    return theta0, w


def linearize_flat_feet(chain: FlatFeetChain, theta0, front_wrench,
                        sample_time_s: float = SAMPLE_TIME_S) -> FlatFeetLinearModel:
    """The reduced linear model (module docstring) from the static-torque derivatives."""
    theta0, w = _check_point(chain, theta0, front_wrench)
    d = chain.dyn
    N = chain.admissible_basis(theta0)
    Mr = N.T @ d.mass_matrix(theta0) @ N
    Kr = N.T @ chain.static_stiffness(theta0, w) @ N
    Dr = N.T @ np.diag(d.viscous_nms) @ N
    Br = N.T @ chain._S.T
    Minv = np.linalg.inv(Mr)
    A = np.block([[np.zeros((N_DOF, N_DOF)), np.eye(N_DOF)], [-Minv @ Kr, -Minv @ Dr]])
    B = np.vstack([np.zeros((N_DOF, len(ACT_INDEX))), Minv @ Br])
    return _finish(A, B, N, theta0, chain.static_torque_nm(theta0, w), w, sample_time_s,
                   chain.root)


def linearize_flat_feet_fd(chain: FlatFeetChain, theta0, front_wrench,
                           sample_time_s: float = SAMPLE_TIME_S, eps: float = 1e-6
                           ) -> FlatFeetLinearModel:
    """The check: central differences of the constrained forward dynamics (KKT) along the
    admissible directions N, xi'' = N^T theta''."""
    theta0, w = _check_point(chain, theta0, front_wrench)
    N = chain.admissible_basis(theta0)
    u0 = chain.static_torque_nm(theta0, w)
    z = np.zeros(N_JOINTS)

    def xdd(th, thd, u):
        return N.T @ chain.forward_dynamics(th, thd, u)[0]

    A = np.zeros((2 * N_DOF, 2 * N_DOF))
    A[:N_DOF, N_DOF:] = np.eye(N_DOF)
    for k in range(N_DOF):
        e = eps * N[:, k]
        A[N_DOF:, k] = (xdd(theta0 + e, z, u0) - xdd(theta0 - e, z, u0)) / (2 * eps)
        A[N_DOF:, N_DOF + k] = (xdd(theta0, e, u0) - xdd(theta0, -e, u0)) / (2 * eps)
    B = np.zeros((2 * N_DOF, len(ACT_INDEX)))
    for k in range(len(ACT_INDEX)):
        e = np.zeros(len(ACT_INDEX))
        e[k] = eps
        B[N_DOF:, k] = (xdd(theta0, z, u0 + e) - xdd(theta0, z, u0 - e)) / (2 * eps)
    return _finish(A, B, N, theta0, u0, w, sample_time_s, chain.root)


__all__ = ["N_CONSTRAINTS", "N_DOF", "FlatFeetChain", "FlatFeetLinearModel",
           "linearize_flat_feet", "linearize_flat_feet_fd"]
