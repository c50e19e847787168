"""Vectorised forward kinematics over N configurations at once (pure numpy).

The same tree and numbers as the URDF that Pinocchio loads (one description), evaluated
for whole trajectories and candidate sweeps where a per-sample Pinocchio call would be
the bottleneck.  Seed eq. 5.10-5.11: every link frame is its parent's composed with the
joint rotation about the joint axis,

    R_i = R_parent R_axis(sign_i * theta_i),   p_i = p_parent + R_parent o_i,

and every link CoM is P_i = p_i + R_i b_i.  Cross-checked against Pinocchio in the tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aaubot.kinematics.rotations import rot_x, rot_y, rot_z
from aaubot.robot.description import RobotDescription, default_description
from aaubot.robot.joints import N_JOINTS

_ROT = {"x": rot_x, "y": rot_y, "z": rot_z}


@dataclass(frozen=True)
class BatchState:
    """World-frame kinematics of N configurations (link order of the description)."""

    link_position_m: np.ndarray  # (N, L, 3) link frame origins (= parent joint axes)
    link_rotation: np.ndarray  # (N, L, 3, 3)
    link_com_m: np.ndarray  # (N, L, 3)
    joint_position_m: np.ndarray  # (N, 19, 3) seed order
    com_m: np.ndarray  # (N, 3) whole-body CoM, seed eq. 2.1
    sole_position_m: dict[str, np.ndarray]  # side -> (N, 3) toe-joint point
    sole_rotation: dict[str, np.ndarray]  # side -> (N, 3, 3) foot axes

    @property
    def gcom_m(self) -> np.ndarray:
        """(N, 2) ground projection of the CoM (x, y)."""
        return self.com_m[:, :2]


class BatchKinematics:
    """Vectorised FK for one robot description."""

    def __init__(self, desc: RobotDescription | None = None):
        self.desc = desc or default_description()
        links = self.desc.links
        self.link_names = tuple(lk.name for lk in links)
        index = {lk.name: k for k, lk in enumerate(links)}
        self.parent = [None if lk.parent is None else index[lk.parent] for lk in links]
        for k, p in enumerate(self.parent):
            if p is not None and p >= k:
                raise ValueError("description links must list parents before children")
        self.origin = np.array([lk.joint_origin_m for lk in links], dtype=float)
        self.com_local = np.array([lk.inertial.com_m for lk in links], dtype=float)
        self.mass = np.array([lk.inertial.mass_kg for lk in links], dtype=float)
        self.inertia_local = np.array([np.diag(lk.inertial.inertia_kg_m2) for lk in links])
        self.joint_index = [None if lk.parent_joint is None else lk.parent_joint.index
                            for lk in links]
        self.axis = [None if lk.parent_joint is None else self.desc.joint(lk.parent_joint)
                     for lk in links]
        self.link_of_joint = np.zeros(N_JOINTS, dtype=int)
        for k, j in enumerate(self.joint_index):
            if j is not None:
                self.link_of_joint[j] = k
        self.foot_link = {s: index[f"{s}_foot"] for s in ("right", "left")}
        self.toe_joint_m = np.array(self.desc.foot.toe_joint_m, dtype=float)

    def evaluate(self, q_rad: np.ndarray, base_position_m: np.ndarray | None = None,
                 base_rotation: np.ndarray | None = None) -> BatchState:
        """FK for q (N, 19) seed angles and the pelvis pose in the world (default identity)."""
        q = np.atleast_2d(np.asarray(q_rad, dtype=float))
        if q.shape[1] != N_JOINTS:
            raise ValueError(f"q must have {N_JOINTS} columns, got {q.shape}")
        n = len(q)
        L = len(self.link_names)
        P = np.zeros((n, L, 3))
        R = np.zeros((n, L, 3, 3))
        P[:, 0] = 0.0 if base_position_m is None else np.broadcast_to(base_position_m, (n, 3))
        R[:, 0] = np.eye(3) if base_rotation is None else np.broadcast_to(base_rotation,
                                                                          (n, 3, 3))
        for k in range(1, L):
            p = self.parent[k]
            spec = self.axis[k]
            P[:, k] = P[:, p] + R[:, p] @ self.origin[k]
            R[:, k] = R[:, p] @ _ROT[spec.seed_axis](spec.model_axis_sign * q[:, spec.joint.index])
        com_links = P + np.einsum("nlij,lj->nli", R, self.com_local)
        com = np.einsum("l,nli->ni", self.mass, com_links) / self.mass.sum()
        sole_p, sole_R = {}, {}
        for side, k in self.foot_link.items():
            sole_R[side] = R[:, k]
            sole_p[side] = P[:, k] + R[:, k] @ self.toe_joint_m
        return BatchState(P, R, com_links, P[:, self.link_of_joint], com, sole_p, sole_R)

    def on_support(self, q_rad: np.ndarray, support: str) -> BatchState:
        """FK with the support sole frame at the world origin, axes aligned (seed 5.4)."""
        s0 = self.evaluate(q_rad)
        Rs, ps = s0.sole_rotation[support], s0.sole_position_m[support]
        Rb = np.swapaxes(Rs, -1, -2)  # world <- pelvis = (pelvis <- sole)^-1
        pb = -np.einsum("nij,nj->ni", Rb, ps)
        return self.evaluate(q_rad, pb, Rb)
