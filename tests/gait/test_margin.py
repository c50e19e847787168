"""Stability margin sign convention (seed eq. 6.1-6.3): positive inside, negative outside,
the batched version equal to the kinematics module's."""

import numpy as np
import pytest

from aaubot.gait.evaluate import batch_margin
from aaubot.kinematics.support import convex_polygon, stability_margin

SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])  # CCW


def test_known_answers_on_a_square():
    pts = np.array([[[0.5, 0.5]], [[0.5, 0.9]], [[1.2, 0.5]], [[0.5, -0.3]], [[1.0, 0.4]]])
    m = batch_margin([SQUARE], pts)[:, 0]
    # inside: distance to the nearest edge; outside: minus the distance; on an edge: 0
    assert m == pytest.approx([0.5, 0.1, -0.2, -0.3, 0.0], abs=1e-12)


def test_batched_equals_reference_for_random_polygons():
    rng = np.random.default_rng(7)
    polys = [convex_polygon(rng.normal(size=(rng.integers(3, 12), 2))) for _ in range(6)]
    pts = rng.normal(scale=1.5, size=(200, 6, 2))
    m = batch_margin(polys, pts)
    for c, P in enumerate(polys):
        ref = stability_margin(P, pts[:, c])
        assert np.allclose(m[:, c], ref, atol=1e-12)  # same formula, float64 rounding only
    # the sign says inside/outside (eq. 6.3): compare with a point-in-hull test
    from matplotlib.path import Path

    for c, P in enumerate(polys):
        inside = Path(P).contains_points(pts[:, c])
        clear = np.abs(m[:, c]) > 1e-9
        assert np.array_equal(inside[clear], m[clear, c] > 0)


def test_vectorised_support_margin_equals_the_kinematics_module():
    """contact points + hull-free margin == support_polygon + stability_margin, for random
    foot poses (yawed, pitched, toes bent) in every support phase."""
    from aaubot.dynamics.phases import SupportPhase
    from aaubot.gait.evaluate import contact_points_batch, hull_margin
    from aaubot.kinematics.rotations import rot_y, rot_z
    from aaubot.kinematics.support import contacts_of_phase, support_polygon
    from aaubot.robot.description import default_description

    desc = default_description()
    rng = np.random.default_rng(11)
    C = 25
    pos = {"right": np.c_[rng.uniform(-0.2, 0.2, C), rng.uniform(-0.25, -0.05, C), np.zeros(C)],
           "left": np.c_[rng.uniform(-0.2, 0.2, C), rng.uniform(0.05, 0.25, C), np.zeros(C)]}
    rot = {s: rot_z(rng.uniform(-0.3, 0.3, C)) @ rot_y(rng.uniform(0.0, 0.3, C))
           for s in pos}
    toe = {s: rng.uniform(-0.3, 0.0, C) for s in pos}
    query = rng.uniform(-0.4, 0.4, size=(60, C, 2))
    for phase in SupportPhase:
        for with_toes in (True, False):
            pts = np.concatenate([contact_points_batch(desc, contact, pos[side], rot[side],
                                                       toe[side], with_toes)
                                  for side, contact in contacts_of_phase(phase).items()],
                                 axis=1)[..., :2]
            m = hull_margin(pts, query)
            for c in range(C):
                poly = support_polygon(phase, (pos["right"][c], rot["right"][c]),
                                       (pos["left"][c], rot["left"][c]),
                                       right_toe_rad=toe["right"][c],
                                       left_toe_rad=toe["left"][c], with_toes=with_toes,
                                       desc=desc)
                ref = stability_margin(poly, query[:, c])
                # same lines, float64 rounding only
                assert np.allclose(m[:, c], ref, atol=1e-12), (phase, with_toes, c)
