"""Spline boundary conditions of seed 6.3.2 (clamped where a slope is prescribed, natural at
free ends, C2 at interior knots), and column-wise batching."""

import numpy as np
import pytest

from aaubot.errors import ConfigError
from aaubot.gait.splines import Knot, SplineChannel

# Tolerances: the spline solves small tridiagonal systems in float64, so knot values and
# slopes are reproduced to ~1e-12; 1e-9 leaves room for conditioning of uneven knots.
TOL = 1e-9


def _channel():
    # like a swing ankle z (eq. 6.10-6.11): free start, slopes at t2, t3, t4, plus a
    # free interior knot between t3 and t4 to exercise C2 continuity
    return SplineChannel([Knot(0.0, 0.3), Knot(1.0, 0.5, 0.0), Knot(1.7, 0.9),
                          Knot(2.5, 1.2, 0.0), Knot(3.1, 0.7), Knot(4.0, 0.2, -0.5)])


def test_passes_through_every_knot():
    ch = _channel()
    for k in ch.knots:
        assert ch(np.array([k.time_s]))[0] == pytest.approx(k.value, abs=TOL)


def test_prescribed_slopes_hold():
    ch = _channel()
    for k in ch.knots:
        if k.slope is not None:
            # evaluate just inside both neighbouring pieces: the slope is continuous (C1)
            for t in (k.time_s - 1e-7, k.time_s + 1e-7):
                if ch.start_s <= t <= ch.end_s:
                    assert ch(np.array([t]), 1)[0] == pytest.approx(k.slope, abs=1e-5)


def test_natural_free_end_and_c2_interior():
    ch = _channel()
    # free first knot: natural condition, second derivative zero
    assert ch(np.array([0.0]), 2)[0] == pytest.approx(0.0, abs=TOL)
    # free interior knots (1.7, 3.1): second derivative continuous across them
    for t in (1.7, 3.1):
        a, b = ch(np.array([t - 1e-9, t + 1e-9]), 2)
        assert a == pytest.approx(b, abs=1e-5)  # 1e-9 s apart: third derivative x 2e-9


def test_equal_values_with_zero_slopes_hold_still():
    # a stance foot or the waist during single support (eq. 6.16-6.20): no motion at all
    ch = SplineChannel([Knot(0.0, 0.4, 0.0), Knot(2.0, 0.4), Knot(5.0, 0.4, 0.0)])
    t = np.linspace(0, 5, 101)
    assert np.allclose(ch(t), 0.4, atol=TOL)


def test_columns_equal_scalar_splines():
    vals = np.array([0.1, -0.2, 0.35])
    slopes = np.array([0.0, 1.0, -2.0])
    batched = SplineChannel([Knot(0.0, 0.0, 0.0), Knot(1.0, vals), Knot(2.0, 2 * vals, slopes)])
    t = np.linspace(0, 2, 57)
    out = batched(t)
    assert out.shape == (57, 3)
    for c in range(3):
        single = SplineChannel([Knot(0.0, 0.0, 0.0), Knot(1.0, vals[c]),
                                Knot(2.0, 2 * vals[c], slopes[c])])
        assert np.allclose(out[:, c], single(t), atol=TOL)


def test_holds_outside_and_merges_coincident_knots():
    ch = SplineChannel([Knot(0.0, 1.0, 0.0), Knot(1.0, 2.0), Knot(1.0, 2.0, 0.0),
                        Knot(2.0, 0.0, 0.0)])
    assert len(ch.knots) == 3 and ch.knots[1].slope == 0.0
    assert ch(np.array([-1.0, 3.0])).tolist() == pytest.approx([1.0, 0.0])
    assert ch(np.array([-1.0, 3.0]), 1).tolist() == [0.0, 0.0]
    with pytest.raises(ConfigError, match="two different values"):
        SplineChannel([Knot(0.0, 1.0), Knot(0.0, 2.0), Knot(1.0, 0.0)])
