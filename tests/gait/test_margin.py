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
