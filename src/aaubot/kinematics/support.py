"""Support polygons per support phase and the stability margin (seed 2.2, 6.3.1).

Support area (seed 2.2): the convex hull of all contact points with the ground.  Contact
sets per phase (seed eq. 5.35, Fig. 2.4-2.7), the named foot X being the support foot in
SSP and the rear foot in DSP:

=============  =========================================================
SSP-X          X flat (sole, plus its toe plate when ``with_toes``)
SSP-X-T        X on its toe plate only
DSP-X          both feet flat
DSP-X-T        X on its toe plate, the other foot flat
DSP-X-TH       X on its toe plate, the other foot on its heel edge only
=============  =========================================================

Stability margin (eq. 6.1-6.3): the smallest signed distance of the point to the lines of
the polygon's edges, positive inside.  Eq. 6.2 as printed is positive inside only for
clockwise vertex order; we keep vertices counter-clockwise (as seen from above, z up) and
use  d_i = (v_i x (p - x_i))_z / |v_i|,  which is eq. 6.2 with the orientation made
explicit.  Inside the polygon the margin equals the distance to the boundary; outside it
is negative with |margin| <= the distance to the polygon (equal except beyond a corner).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull

from aaubot.dynamics.phases import SupportPhase
from aaubot.kinematics.rotations import rot_y
from aaubot.robot.description import RobotDescription, default_description

Pose = tuple[np.ndarray, np.ndarray]  # (position (3,), rotation (3, 3)) in the world


def _corners_world(pose: Pose, corners_local: np.ndarray) -> np.ndarray:
    p, R = np.asarray(pose[0], dtype=float), np.asarray(pose[1], dtype=float)
    return p + corners_local @ R.T


def foot_contact_points(desc: RobotDescription, sole_pose: Pose, contact: str,
                        toe_angle_rad: float = 0.0, with_toes: bool = True) -> np.ndarray:
    """World contact points (k, 3) of one foot: ``contact`` in {'flat', 'toe', 'heel'}.

    ``sole_pose`` is the sole frame (origin at the toe joint, foot axes)."""
    f = desc.foot
    sole_local = f.sole_corners_m() - np.array(f.toe_joint_m)  # relative to the toe joint
    toe_local = f.toe_corners_m()
    if contact == "flat":
        pts = [_corners_world(sole_pose, sole_local)]
        if with_toes:
            R_toe = np.asarray(sole_pose[1]) @ rot_y(toe_angle_rad)
            pts.append(_corners_world((sole_pose[0], R_toe), toe_local))
        return np.vstack(pts)
    if contact == "toe":
        R_toe = np.asarray(sole_pose[1]) @ rot_y(toe_angle_rad)
        return _corners_world((sole_pose[0], R_toe), toe_local)
    if contact == "heel":
        heel = sole_local[np.isclose(sole_local[:, 0], sole_local[:, 0].min())]
        return _corners_world(sole_pose, heel)
    raise ValueError(f"contact must be 'flat', 'toe' or 'heel', not {contact!r}")


def contacts_of_phase(phase: SupportPhase) -> dict[str, str]:
    """Which foot touches how, per seed phase: {'right': 'flat'|'toe'|'heel', ...}."""
    x = phase.side
    other = "left" if x == "right" else "right"
    name = phase.name  # e.g. DSP_L_TH
    if not phase.is_double_support:
        return {x: "toe" if name.endswith("_T") else "flat"}
    if name.endswith("_TH"):
        return {x: "toe", other: "heel"}
    if name.endswith("_T"):
        return {x: "toe", other: "flat"}
    return {x: "flat", other: "flat"}


def convex_polygon(points_xy: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull vertices (K, 2) of planar points."""
    pts = np.asarray(points_xy, dtype=float)[:, :2]
    hull = ConvexHull(pts)
    return pts[hull.vertices]  # scipy returns 2-D hull vertices counter-clockwise


def support_polygon(phase: SupportPhase | str, right_sole_pose: Pose, left_sole_pose: Pose,
                    right_toe_rad: float = 0.0, left_toe_rad: float = 0.0,
                    with_toes: bool = True, desc: RobotDescription | None = None) -> np.ndarray:
    """(K, 2) counter-clockwise support polygon in the world xy plane for a phase."""
    desc = desc or default_description()
    phase = SupportPhase.parse(phase)
    poses = {"right": (right_sole_pose, right_toe_rad), "left": (left_sole_pose, left_toe_rad)}
    pts = [foot_contact_points(desc, poses[s][0], c, poses[s][1], with_toes)
           for s, c in contacts_of_phase(phase).items()]
    return convex_polygon(np.vstack(pts))


def stability_margin(polygon_xy: np.ndarray, points_xy: np.ndarray) -> np.ndarray:
    """Signed stability margin (M,) of points to a CCW convex polygon, seed eq. 6.2-6.3.

    Positive inside, zero on the boundary, negative outside."""
    V = np.asarray(polygon_xy, dtype=float)
    P = np.atleast_2d(np.asarray(points_xy, dtype=float))[:, :2]
    edge = np.roll(V, -1, axis=0) - V  # v_i from x_i to x_{i+1}
    length = np.linalg.norm(edge, axis=1)
    keep = length > 1e-12
    edge, start, length = edge[keep], V[keep], length[keep]
    rel = P[:, None, :] - start[None, :, :]
    d = (edge[None, :, 0] * rel[..., 1] - edge[None, :, 1] * rel[..., 0]) / length[None, :]
    return d.min(axis=1)


def stability_index(margins_m: np.ndarray, lower_bound_m: float = 0.0) -> int:
    """Number of samples whose margin is at least the lower bound (seed 6.3.1, eq. 6.4's
    stabIndex of one trajectory)."""
    return int(np.count_nonzero(np.asarray(margins_m) >= lower_bound_m))
