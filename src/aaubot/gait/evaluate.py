"""Score sampled gait plans for C candidates at once: IK, GCoM, ZMP, margins, feasibility.

Pipeline (all vectorised over the N samples and C candidates, chunked to bound memory):

1. closed-form IK (seed 5.7) of every sample -> q (N, C, 19), reachability;
2. vectorised FK of the commanded pelvis pose -> link CoMs, GCoM (eq. 2.1);
3. ZMP from the motion (eq. 2.7-2.8 with the rotational terms), second-order finite
   differences in time;
4. the support polygon of every phase segment (eq. 6.1-6.3, toe plates per ``with_toes``)
   and the signed stability margin of the scored point (GCoM for the static gait, ZMP for
   the dynamic gaits) at every sample; the stability index (eq. 6.4) with a lower bound;
5. hard feasibility: IK reachable, Table 5.3 joint limits and Table 5.2 velocity limits at
   every sample, feet above the ground and clear of each other, and -- wherever the ZMP is
   computed -- friction: the ground wrench must not make the support foot slide or twist
   (below, deviation G14).

Friction (seed eq. D.16 gives mu = 0.5 for the foot on the floor).  The ground wrench of
the motion, reduced to the ZMP, is a horizontal force F_xy, the normal force F_z and a free
moment tau_z about the vertical.  A flat sole under uniform pressure can resist twisting up
to mu F_z r_eff, r_eff the mean distance of the sole area from its centre (heel to toe-plate
tip x width: 0.085 m); the combined sliding and twisting limit is approximated by the
ellipse of Goyal's limit surface, so the friction a sample needs is::

    mu_req = sqrt((|F_xy| / F_z)^2 + (|tau_z| / (F_z r_eff))^2)   single support
    mu_req = |F_xy| / F_z                                          double support

(two feet resist twisting with the lever of their separation, >= 0.16 m, so sliding
decides there).  Feasible: mu_req <= mu at every sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aaubot.gait.task import TaskPlan, TaskSamples
from aaubot.kinematics.batch import BatchKinematics
from aaubot.kinematics.ik import IKStatus, InverseKinematics
from aaubot.kinematics.rotations import rot_y
from aaubot.kinematics.support import contacts_of_phase, convex_polygon
from aaubot.kinematics.zmp import ground_wrench_from_links
from aaubot.robot.description import default_description
from aaubot.robot.mjcf import FRICTION_MU

LIMIT_TOLERANCE_RAD = 1e-9
"""Slack on Table 5.3 for values on a limit up to rounding (as the IK's)."""
FEET_CLEARANCE_M = 0.01
"""Minimum lateral gap between the foot plates while they overlap in x (G6)."""
GROUND_TOLERANCE_M = 1e-4
"""How far a foot corner may dip below the ground plane (rounding of the rolling foot)."""
MAX_POSES_PER_CHUNK = 40_000


@dataclass(frozen=True)
class Evaluation:
    """Per-sample arrays (N, C, ...) and per-candidate scores (C,)."""

    time_s: np.ndarray
    phase_index: np.ndarray
    q_rad: np.ndarray  # (N, C, 19)
    qd_rad_s: np.ndarray  # (N, C, 19)
    ik_status: np.ndarray  # (N, C)
    com_m: np.ndarray  # (N, C, 3)
    zmp_m: np.ndarray  # (N, C, 2)
    margin_m: np.ndarray  # (N, C) of the scored point
    gcom_margin_m: np.ndarray
    zmp_margin_m: np.ndarray
    support_points: list  # [segment] -> (C, K, 2) contact points; hull = support polygon
    scored_point: str  # "gcom" | "zmp"
    lower_bound_m: float
    # per candidate
    ik_ok: np.ndarray
    joint_limits_ok: np.ndarray
    velocity_limits_ok: np.ndarray
    ground_ok: np.ndarray
    feet_clear_ok: np.ndarray
    joint_excess_rad: np.ndarray  # (C, 19) largest excess beyond a Table 5.3 limit (<=0: ok)
    worst_limit_joint: np.ndarray  # seed joint number with the largest excess (0: none)
    worst_limit_excess_rad: np.ndarray  # >0: by how much a limit is broken
    worst_velocity_joint: np.ndarray
    worst_velocity_ratio: np.ndarray  # max |qd| / vmax
    stability_margin_m: np.ndarray
    stability_index: np.ndarray
    friction_required: np.ndarray  # (N, C) mu_req (module docstring); NaN: ZMP not computed
    max_friction_required: np.ndarray  # (C,) NaN when not computed
    friction_mu: float
    friction_ok: np.ndarray  # (C,) True also when not computed (then unchecked)

    @property
    def feasible(self) -> np.ndarray:
        return (self.ik_ok & self.joint_limits_ok & self.velocity_limits_ok & self.ground_ok
                & self.feet_clear_ok & self.friction_ok)

    @property
    def gcom_m(self) -> np.ndarray:
        return self.com_m[..., :2]

    def polygon(self, segment: int, candidate: int = 0) -> np.ndarray:
        """CCW support polygon (K, 2) of a segment for one candidate (seed 2.2)."""
        return convex_polygon(self.support_points[segment][candidate])

    def reason(self, c: int, desc=None) -> str:
        """Why candidate c is infeasible ('' if it is feasible)."""
        desc = desc or default_description()
        out = []
        if not self.ik_ok[c]:
            st = self.ik_status[:, c]
            bad = st[(st != IKStatus.OK) & (st != IKStatus.JOINT_LIMIT)]
            out.append(f"IK {IKStatus(int(bad[0])).name.lower()} at "
                       f"t = {self.time_s[np.flatnonzero(st == bad[0])[0]]:.3f} s")
        if not self.joint_limits_ok[c]:
            bad = np.flatnonzero(self.joint_excess_rad[c] > LIMIT_TOLERANCE_RAD)
            order = bad[np.argsort(-self.joint_excess_rad[c, bad])]
            out.append("Table 5.3 limits broken: " + ", ".join(
                f"joint {k + 1} ({desc.joint(k + 1).name}) by "
                f"{np.degrees(self.joint_excess_rad[c, k]):.2f} deg" for k in order))
        if not self.velocity_limits_ok[c]:
            j = desc.joint(int(self.worst_velocity_joint[c]))
            out.append(f"joint {j.number} ({j.name}) at {self.worst_velocity_ratio[c]:.2f} x "
                       "its Table 5.2 velocity limit")
        if not self.ground_ok[c]:
            out.append("a foot goes below the ground")
        if not self.feet_clear_ok[c]:
            out.append(f"feet closer than {FEET_CLEARANCE_M} m laterally")
        if not self.friction_ok[c]:
            k = int(np.nanargmax(self.friction_required[:, c]))
            out.append(f"the feet need friction {self.max_friction_required[c]:.2f} > mu = "
                       f"{self.friction_mu:g} (sliding/twisting, t = {self.time_s[k]:.3f} s)")
        return "; ".join(out)


def sole_twist_radius_m(desc) -> float:
    """Mean distance of the flat sole's area (heel edge to the toe plate's tip, full width)
    from its centre: the lever of twisting friction under uniform pressure (module
    docstring).  Closed form for a rectangle with half sides a, b, d = sqrt(a^2 + b^2)::

        r_eff = [2 a b d + a^3 ln((b + d) / a) + b^3 ln((a + d) / b)] / (6 a b)
    """
    f = desc.foot
    a = 0.5 * (f.toe_joint_m[0] + f.toe_length_m - f.heel_x_m)
    b = 0.5 * f.sole_width_m
    d = float(np.hypot(a, b))
    return float((2 * a * b * d + a ** 3 * np.log((b + d) / a) + b ** 3 * np.log((a + d) / b))
                 / (6 * a * b))


def _angular_velocity(R: np.ndarray, time_s: np.ndarray) -> np.ndarray:
    """omega with hat(omega) = Rdot R^T (world), central differences along axis 0."""
    Rdot = np.gradient(R, time_s, axis=0)
    W = Rdot @ np.swapaxes(R, -1, -2)
    return 0.5 * np.stack([W[..., 2, 1] - W[..., 1, 2], W[..., 0, 2] - W[..., 2, 0],
                           W[..., 1, 0] - W[..., 0, 1]], axis=-1)


class Evaluator:
    """Reusable IK + FK + scoring machinery for one robot description."""

    def __init__(self, desc=None, friction_mu: float = FRICTION_MU):
        self.desc = desc or default_description()
        self.friction_mu = float(friction_mu)
        self.twist_radius_m = sole_twist_radius_m(self.desc)
        self.ik = InverseKinematics(self.desc)
        self.kin = BatchKinematics(self.desc)
        self.lower = self.desc.lower_rad
        self.upper = self.desc.upper_rad
        self.vmax = self.desc.max_velocity_rad_s

    # --- per-sample kinematics --------------------------------------------------------------
    def solve(self, s: TaskSamples, links: bool = True):
        """q (N, C, 19), IK status (N, C), link CoMs (N, C, L, 3) and rotations
        (N, C, L, 3, 3) (None unless ``links``), whole-body CoM (N, C, 3)."""
        N, C = s.shape
        flat = lambda a: a.reshape((N * C,) + a.shape[2:])  # noqa: E731
        res = self.ik.solve(flat(s.pelvis_position_m), flat(s.pelvis_rotation),
                            flat(s.sole_position_m["right"]), flat(s.foot_rotation["right"]),
                            flat(s.sole_position_m["left"]), flat(s.foot_rotation["left"]),
                            torso_rotation=flat(s.torso_rotation), arms_rad=flat(s.arms_rad),
                            toes_rad=np.stack([flat(s.toe_rad["right"]),
                                               flat(s.toe_rad["left"])], axis=1),
                            check=False)
        com, link_com, link_rot = self.fk(res.q_rad, flat(s.pelvis_position_m),
                                          flat(s.pelvis_rotation), links)
        L = len(self.kin.link_names)
        return (res.q_rad.reshape(N, C, -1), res.status.reshape(N, C),
                None if link_com is None else link_com.reshape(N, C, L, 3),
                None if link_rot is None else link_rot.reshape(N, C, L, 3, 3),
                com.reshape(N, C, 3))

    def fk(self, q_rad: np.ndarray, pelvis_position_m: np.ndarray, pelvis_rotation: np.ndarray,
           links: bool = True):
        """Whole-body CoM (M, 3) (eq. 2.1) and optionally every link's CoM (M, L, 3) and
        rotation (M, L, 3, 3): the tree of :class:`~aaubot.kinematics.batch.BatchKinematics`
        (same description, same formulas R_i = R_parent R_axis(sign theta_i),
        p_i = p_parent + R_parent o_i, P_i = p_i + R_i b_i) with each elementary rotation
        applied to the parent's columns instead of a 3x3 matrix product (~8x faster;
        cross-checked in the tests)."""
        kin = self.kin
        M = len(q_rad)
        n_links = len(kin.link_names)
        cols: list = [None] * n_links
        pos: list = [None] * n_links
        Rp = np.asarray(pelvis_rotation, dtype=float)
        cols[0] = (Rp[:, :, 0], Rp[:, :, 1], Rp[:, :, 2])
        pos[0] = np.asarray(pelvis_position_m, dtype=float)
        com = np.zeros((M, 3))
        link_com = np.empty((M, n_links, 3)) if links else None
        for k in range(n_links):
            if k > 0:
                par, spec, o = kin.parent[k], kin.axis[k], kin.origin[k]
                c0, c1, c2 = cols[par]
                pos[k] = pos[par] + o[0] * c0 + o[1] * c1 + o[2] * c2
                a = spec.model_axis_sign * q_rad[:, spec.joint.index]
                c, sn = np.cos(a)[:, None], np.sin(a)[:, None]
                if spec.seed_axis == "x":
                    cols[k] = (c0, c * c1 + sn * c2, c * c2 - sn * c1)
                elif spec.seed_axis == "y":
                    cols[k] = (c * c0 - sn * c2, c1, sn * c0 + c * c2)
                else:
                    cols[k] = (c * c0 + sn * c1, c * c1 - sn * c0, c2)
            b = kin.com_local[k]
            c0, c1, c2 = cols[k]
            pk = pos[k] + b[0] * c0 + b[1] * c1 + b[2] * c2
            com += kin.mass[k] * pk
            if links:
                link_com[:, k] = pk
        com /= kin.mass.sum()
        link_rot = np.stack([np.stack(c, axis=-1) for c in cols], axis=1) if links else None
        return com, link_com, link_rot

    def zmp(self, time_s, link_com, link_rot) -> np.ndarray:
        """(N, C, 2) ZMP of eq. 2.7-2.8 (rotational terms) from sampled link motion."""
        return self.zmp_and_wrench(time_s, link_com, link_rot)[0]

    def zmp_and_wrench(self, time_s, link_com, link_rot):
        """ZMP (N, C, 2) and, at the ZMP, the horizontal force ratio |F_xy| / F_z and the
        free moment ratio |tau_z| / F_z (m), both (N, C); NaN where the ground would pull."""
        N, C, L = link_com.shape[:3]
        vel = np.gradient(link_com, time_s, axis=0)
        acc = np.gradient(vel, time_s, axis=0)
        omega = _angular_velocity(link_rot, time_s)
        omega_dot = np.gradient(omega, time_s, axis=0)
        inertia = link_rot @ self.kin.inertia_local[None, None] @ np.swapaxes(link_rot, -1, -2)
        f = lambda a: a.reshape((N * C,) + a.shape[2:])  # noqa: E731
        F, M = ground_wrench_from_links(self.kin.mass, f(link_com), f(acc), f(inertia),
                                        f(omega), f(omega_dot))
        pulls = F[:, 2] <= 0  # the ground cannot pull: no ZMP (NaN, scored as unstable)
        Fz = np.where(pulls, np.nan, F[:, 2])
        z = np.stack([-M[:, 1] / Fz, M[:, 0] / Fz], axis=1)  # eq. 2.7-2.8 on z = 0
        slide = np.hypot(F[:, 0], F[:, 1]) / Fz
        tau_z = M[:, 2] - (z[:, 0] * F[:, 1] - z[:, 1] * F[:, 0])  # moment about the ZMP
        twist = np.abs(tau_z) / Fz
        return z.reshape(N, C, 2), slide.reshape(N, C), twist.reshape(N, C)

    # --- support polygons ---------------------------------------------------------------
    def support_points(self, plan: TaskPlan, with_toes: bool) -> list[np.ndarray]:
        """[segment] -> (C, K, 2) ground contact points of the phase's feet (their convex hull
        is the support polygon, seed 2.2), from the feet at mid-segment."""
        mids = np.array([0.5 * (sg.start_s + sg.end_s) for sg in plan.segments])
        s = plan.sample(mids)
        out = []
        for i, sg in enumerate(plan.segments):
            pts = [contact_points_batch(self.desc, contact, s.sole_position_m[side][i],
                                        s.foot_rotation[side][i], s.toe_rad[side][i],
                                        with_toes)
                   for side, contact in contacts_of_phase(sg.phase).items()]
            out.append(np.concatenate(pts, axis=1)[..., :2])
        return out

    def margins(self, plan, points, phase_index, query) -> np.ndarray:
        """(N, C) signed margin of query points (N, C, 2) to their segment's support polygon
        (eq. 6.2-6.3, vectorised over samples and candidates); no ZMP (NaN) -> -inf."""
        N, C = query.shape[:2]
        out = np.full((N, C), np.nan)
        for i in range(len(plan.segments)):
            m = phase_index == i
            if m.any():
                out[m] = hull_margin(points[i], query[m])
        return np.where(np.isnan(out), -np.inf, out)

    # --- whole evaluation -----------------------------------------------------------------
    def evaluate(self, plan: TaskPlan, time_s: np.ndarray, scored_point: str = "gcom",
                 lower_bound_m: float = 0.0, with_toes: bool = True,
                 compute_zmp: bool | None = None) -> Evaluation:
        """Score all candidates of ``plan`` at ``time_s``.  The ZMP (finite differences of
        every link's motion, the costliest step) is computed when it is scored or when
        ``compute_zmp``; otherwise it is left NaN."""
        if scored_point not in ("gcom", "zmp"):
            raise ValueError("scored_point must be 'gcom' or 'zmp'")
        want_zmp = scored_point == "zmp" if compute_zmp is None else compute_zmp
        t = np.asarray(time_s, dtype=float)
        N, C = len(t), plan.n_candidates
        per = max(1, MAX_POSES_PER_CHUNK // max(N, 1))
        samples = plan.sample(t)
        parts = []
        for c0 in range(0, C, per):
            cols = slice(c0, min(C, c0 + per))
            parts.append(self._chunk(_columns(samples, cols), t, want_zmp))
        cat = lambda k: np.concatenate([p[k] for p in parts], axis=1)  # noqa: E731
        q, status, com, zmp, ground, gap = (cat(k) for k in ("q", "status", "com", "zmp",
                                                             "ground", "gap"))
        seg = plan.segment_of(t)
        double = np.array([sg.phase.is_double_support for sg in plan.segments])[seg]
        mu_req = np.where(double[:, None], cat("slide"),
                          np.hypot(cat("slide"), cat("twist") / self.twist_radius_m))
        # samples where the ground would pull have no ZMP (NaN): the margin scores them
        # -inf already, the friction check skips them
        mu_max = np.max(np.where(np.isnan(mu_req), -np.inf, mu_req), axis=0)
        mu_max = np.where(np.isneginf(mu_max), np.nan, mu_max)
        pts = self.support_points(plan, with_toes)
        m_g = self.margins(plan, pts, seg, com[..., :2])
        m_z = self.margins(plan, pts, seg, zmp) if want_zmp else np.full_like(m_g, np.nan)
        margin = m_g if scored_point == "gcom" else m_z
        qd = np.gradient(q, t, axis=0)
        # joint limits (Table 5.3) and velocity limits (Table 5.2)
        excess = np.maximum(self.lower - q, q - self.upper)  # (N, C, 19), >0 = violated
        worst_exc = excess.max(axis=0)  # (C, 19)
        worst_joint = worst_exc.argmax(axis=1)
        worst_excess = worst_exc.max(axis=1)
        ratio = (np.abs(qd) / self.vmax).max(axis=0)  # (C, 19)
        reach = ~np.isin(status, [IKStatus.TOO_FAR, IKStatus.TOO_CLOSE, IKStatus.SINGULAR])
        return Evaluation(
            time_s=t, phase_index=seg, q_rad=q, qd_rad_s=qd, ik_status=status, com_m=com,
            zmp_m=zmp, margin_m=margin, gcom_margin_m=m_g, zmp_margin_m=m_z, support_points=pts,
            scored_point=scored_point, lower_bound_m=lower_bound_m,
            ik_ok=reach.all(axis=0),
            joint_limits_ok=worst_excess <= LIMIT_TOLERANCE_RAD,
            velocity_limits_ok=ratio.max(axis=1) <= 1.0,
            ground_ok=ground.min(axis=0) >= -GROUND_TOLERANCE_M,
            feet_clear_ok=gap.min(axis=0) >= FEET_CLEARANCE_M,
            joint_excess_rad=worst_exc,
            worst_limit_joint=np.where(worst_excess > LIMIT_TOLERANCE_RAD, worst_joint + 1, 0),
            worst_limit_excess_rad=worst_excess,
            worst_velocity_joint=ratio.argmax(axis=1) + 1,
            worst_velocity_ratio=ratio.max(axis=1),
            stability_margin_m=margin.min(axis=0),
            stability_index=(margin >= lower_bound_m).sum(axis=0),
            friction_required=mu_req, max_friction_required=mu_max,
            friction_mu=self.friction_mu,
            friction_ok=~(mu_max > self.friction_mu),
        )

    def _chunk(self, s: TaskSamples, t: np.ndarray, want_zmp: bool) -> dict:
        q, status, link_com, link_rot, com = self.solve(s, links=want_zmp)
        if want_zmp:
            zmp, slide, twist = self.zmp_and_wrench(t, link_com, link_rot)
        else:
            zmp = np.full(com.shape[:2] + (2,), np.nan)
            slide = twist = np.full(com.shape[:2], np.nan)
        return {"q": q, "status": status, "com": com, "zmp": zmp, "slide": slide,
                "twist": twist,
                "ground": self._ground(s), "gap": self._feet_gap(s)}

    def _ground(self, s: TaskSamples) -> np.ndarray:
        """(N, C) lowest foot-plate corner height above the ground."""
        f = self.desc.foot
        heel = f.toe_joint_m[0] - f.heel_x_m
        low = []
        for side in ("right", "left"):
            p = s.sole_position_m[side]
            R = s.foot_rotation[side]
            z_heel = p[..., 2] + (R @ np.array([-heel, 0.0, 0.0]))[..., 2]
            toe_R = R @ rot_y(s.toe_rad[side])
            z_tip = p[..., 2] + (toe_R @ np.array([f.toe_length_m, 0.0, 0.0]))[..., 2]
            low.append(np.minimum(np.minimum(p[..., 2], z_heel), z_tip))
        return np.minimum(*low)

    def _feet_gap(self, s: TaskSamples) -> np.ndarray:
        """(N, C) lateral gap between the foot plates where they overlap in x (else +inf)."""
        f = self.desc.foot
        heel = f.toe_joint_m[0] - f.heel_x_m
        pr, pl = s.sole_position_m["right"], s.sole_position_m["left"]
        overlap = (pr[..., 0] - heel <= pl[..., 0] + f.toe_length_m) & \
                  (pl[..., 0] - heel <= pr[..., 0] + f.toe_length_m)
        gap = (pl[..., 1] - pr[..., 1]) - f.sole_width_m
        return np.where(overlap, gap, np.inf)


def contact_points_batch(desc, contact: str, sole_m: np.ndarray, foot_rotation: np.ndarray,
                         toe_rad: np.ndarray, with_toes: bool = True) -> np.ndarray:
    """(C, K, 3) world contact points of one foot for C candidates, as
    :func:`aaubot.kinematics.support.foot_contact_points`: ``flat`` = heel, toe-joint and
    (with toes) toe-tip corners; ``toe`` = the toe plate; ``heel`` = the heel edge.  The
    toe plate's rear corners are the sole's front corners (the toe joint), listed once."""
    f = desc.foot
    heel = f.toe_joint_m[0] - f.heel_x_m
    y0 = f.sole_width_m / 2
    R = np.asarray(foot_rotation, dtype=float)
    p = np.asarray(sole_m, dtype=float)
    sole_local = np.array([[-heel, -y0, 0.0], [-heel, y0, 0.0], [0.0, -y0, 0.0],
                           [0.0, y0, 0.0]])
    tip_local = np.array([[f.toe_length_m, -y0, 0.0], [f.toe_length_m, y0, 0.0]])
    R_toe = R @ rot_y(np.asarray(toe_rad, dtype=float))
    world = lambda Rm, pts: p[:, None, :] + np.einsum("cij,kj->cki", Rm, pts)  # noqa: E731
    if contact == "flat":
        parts = [world(R, sole_local)]
        if with_toes:
            parts.append(world(R_toe, tip_local))
        return np.concatenate(parts, axis=1)
    if contact == "toe":
        return np.concatenate([world(R, sole_local[2:]), world(R_toe, tip_local)], axis=1)
    if contact == "heel":
        return world(R, sole_local[:2])
    raise ValueError(f"contact must be 'flat', 'toe' or 'heel', not {contact!r}")


def hull_margin(points_xy: np.ndarray, query_xy: np.ndarray, eps: float = 1e-12
                ) -> np.ndarray:
    """Signed margins (n, C) of query points (n, C, 2) to the convex hulls of C point sets
    (C, K, 2), seed eq. 6.2-6.3, without building the hulls: a directed pair (i, j) is a
    counter-clockwise hull edge when every point lies on or left of it; the margin is the
    smallest signed distance d = (v x (q - x_i))_z / |v| over those edges (collinear
    sub-edges give the same line).  Positive inside, negative outside."""
    P = np.asarray(points_xy, dtype=float)
    C, K = P.shape[:2]
    i, j = np.nonzero(~np.eye(K, dtype=bool))
    edge = P[:, j] - P[:, i]  # (C, E, 2)
    length = np.linalg.norm(edge, axis=-1)
    rel = P[:, None, :, :] - P[:, i][:, :, None, :]  # (C, E, K, 2)
    cross = edge[..., None, 0] * rel[..., 1] - edge[..., None, 1] * rel[..., 0]
    scale = np.maximum(length, 1e-300)[..., None]
    valid = (length > 1e-9) & np.all(cross / scale >= -1e-9, axis=-1)  # (C, E)
    # keep only the hull edges (a few per candidate), padded with inert ones
    n_e = max(1, int(valid.sum(axis=1).max()))
    order = np.argsort(~valid, axis=1, kind="stable")[:, :n_e]  # valid edges first
    keep = np.take_along_axis(valid, order, axis=1)
    start = np.take_along_axis(P[:, i], order[..., None], axis=1)  # (C, n_e, 2)
    v = np.take_along_axis(edge, order[..., None], axis=1)
    inv = np.where(keep, 1.0 / np.maximum(np.take_along_axis(length, order, axis=1), 1e-300),
                   0.0)
    q = np.asarray(query_xy, dtype=float)
    relq = q[:, :, None, :] - start[None]  # (n, C, n_e, 2)
    d = (v[None, ..., 0] * relq[..., 1] - v[None, ..., 1] * relq[..., 0]) * inv[None]
    d = np.where(keep[None], d, np.inf)
    return d.min(axis=-1)


def batch_margin(polygons: list[np.ndarray], points: np.ndarray) -> np.ndarray:
    """Signed margins (n, C) of points (n, C, 2) to C convex CCW polygons (seed eq. 6.2-6.3):
    d_i = (v_i x (p - x_i))_z / |v_i|, minimum over the edges; positive inside.

    Polygons of different vertex counts are padded with zero-length edges, which are
    ignored (as :func:`aaubot.kinematics.support.stability_margin` does)."""
    C = len(polygons)
    K = max(len(p) for p in polygons)
    V = np.empty((C, K, 2))
    valid = np.zeros((C, K), dtype=bool)
    for c, p in enumerate(polygons):
        k = len(p)
        V[c, :k] = p
        V[c, k:] = p[0]
        valid[c, :k] = True
    edge = np.roll(V, -1, axis=1) - V
    for c, p in enumerate(polygons):  # the closing edge of a padded polygon
        edge[c, len(p) - 1] = p[0] - p[-1]
    length = np.linalg.norm(edge, axis=-1)
    valid &= length > 1e-12
    inv = np.where(valid, 1.0 / np.where(valid, length, 1.0), 0.0)
    rel = points[:, :, None, :] - V[None]  # (n, C, K, 2)
    d = (edge[None, ..., 0] * rel[..., 1] - edge[None, ..., 1] * rel[..., 0]) * inv[None]
    d = np.where(valid[None], d, np.inf)
    return d.min(axis=-1)


def _rows(s: TaskSamples, i: int) -> TaskSamples:
    r = slice(i, i + 1)
    return TaskSamples(
        s.time_s[r], s.phase_index[r], {k: v[r] for k, v in s.sole_position_m.items()},
        {k: v[r] for k, v in s.foot_rotation.items()}, {k: v[r] for k, v in s.toe_rad.items()},
        s.waist_m[r], s.pelvis_position_m[r], s.pelvis_rotation[r], s.torso_rotation[r],
        s.arms_rad[r], {k: v[r] for k, v in s.ankle_m.items()})


def _columns(s: TaskSamples, cols: slice) -> TaskSamples:
    d = {side: v[:, cols] for side, v in s.sole_position_m.items()}
    return TaskSamples(
        s.time_s, s.phase_index, d,
        {k: v[:, cols] for k, v in s.foot_rotation.items()},
        {k: v[:, cols] for k, v in s.toe_rad.items()},
        s.waist_m[:, cols], s.pelvis_position_m[:, cols], s.pelvis_rotation[:, cols],
        s.torso_rotation[:, cols], s.arms_rad[:, cols],
        {k: v[:, cols] for k, v in s.ankle_m.items()})


__all__ = ["Evaluation", "Evaluator", "FEET_CLEARANCE_M", "batch_margin",
           "contact_points_batch", "hull_margin"]
