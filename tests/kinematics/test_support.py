"""Support polygons and the signed stability margin (seed eq. 6.1-6.4)."""

import numpy as np
import pytest
from matplotlib.path import Path

from aaubot.dynamics.phases import SupportPhase
from aaubot.kinematics.batch import BatchKinematics
from aaubot.kinematics.support import (
    contacts_of_phase,
    stability_index,
    stability_margin,
    support_polygon,
)
from aaubot.robot.description import default_description

FOOT = default_description().foot
KIN = BatchKinematics()


def _stance(q=None, support="right"):
    st = KIN.on_support(np.zeros(19) if q is None else q, support)
    return ((st.sole_position_m["right"][0], st.sole_rotation["right"][0]),
            (st.sole_position_m["left"][0], st.sole_rotation["left"][0]))


def _segment_distance(p, a, b):
    ab, ap = b - a, p - a
    t = np.clip((ap @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(ap - t * ab)


def test_ssp_polygon_is_the_sole_with_toe():
    right, left = _stance()
    poly = support_polygon("SSP-R", right, left)
    xs, ys = poly[:, 0], poly[:, 1]
    assert xs.min() == pytest.approx(FOOT.heel_x_m - FOOT.toe_joint_m[0], abs=1e-12)
    assert xs.max() == pytest.approx(FOOT.toe_length_m, abs=1e-12)
    assert ys.max() - ys.min() == pytest.approx(FOOT.sole_width_m, abs=1e-12)
    no_toe = support_polygon("SSP-R", right, left, with_toes=False)
    assert no_toe[:, 0].max() == pytest.approx(0.0, abs=1e-12)
    toe_only = support_polygon("SSP-R-T", right, left)
    assert toe_only[:, 0].min() == pytest.approx(0.0, abs=1e-12)


def test_dsp_polygon_spans_both_feet_and_margin_sign():
    right, left = _stance()
    poly = support_polygon(SupportPhase.DSP_L, right, left)
    gcom = KIN.on_support(np.zeros(19), "right").gcom_m
    m = stability_margin(poly, gcom)[0]
    # Zero pose: GCoM mid-way between the feet; in DSP the polygon's nearest edge is the
    # heel line or the toe line, so the margin is positive and below half the foot length.
    assert 0 < m < (FOOT.toe_length_m - FOOT.heel_x_m + FOOT.toe_joint_m[0]) / 2
    ssp = support_polygon(SupportPhase.SSP_R, right, left)
    assert stability_margin(ssp, gcom)[0] < 0  # GCoM between the feet is outside one foot


@pytest.mark.parametrize("phase", list(SupportPhase))
def test_every_phase_has_a_polygon_with_the_right_feet(phase):
    right, left = _stance()
    contacts = contacts_of_phase(phase)
    assert (len(contacts) == 2) == phase.is_double_support
    poly = support_polygon(phase, right, left)
    assert len(poly) >= 3
    # counter-clockwise: positive signed area
    x, y = poly[:, 0], poly[:, 1]
    assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0


def test_margin_against_independent_point_in_polygon_and_distance():
    """50,000 random points (the seed tried 250) on four polygons: the sign agrees with
    matplotlib's point-in-polygon test everywhere, inside the margin equals the exact
    distance to the boundary, outside it is negative and no larger than that distance."""
    rng = np.random.default_rng(0)
    right, left = _stance(rng.uniform(-0.2, 0.2, 19))
    checked = 0
    for phase in (SupportPhase.SSP_R, SupportPhase.DSP_L, SupportPhase.DSP_R_TH,
                  SupportPhase.SSP_L_T):
        poly = support_polygon(phase, right, left)
        lo, hi = poly.min(0) - 0.1, poly.max(0) + 0.1
        pts = rng.uniform(lo, hi, size=(12500, 2))
        margin = stability_margin(poly, pts)
        inside = Path(np.vstack([poly, poly[:1]])).contains_points(pts)
        edge = np.array([min(_segment_distance(p, poly[i], poly[(i + 1) % len(poly)])
                             for i in range(len(poly))) for p in pts])
        near = edge < 1e-9  # on the boundary either answer is right
        assert np.all((margin > 0)[~near] == inside[~near])
        np.testing.assert_allclose(margin[inside], edge[inside], atol=1e-12)
        assert np.all(-margin[~inside] <= edge[~inside] + 1e-12)
        checked += len(pts)
    assert checked >= 10_000


def test_stability_index_counts_samples_over_the_bound():
    assert stability_index(np.array([0.05, 0.0, -0.01, 0.02]), 0.0) == 3
    assert stability_index(np.array([0.05, 0.0, -0.01, 0.02]), 0.03) == 1


def test_bad_phase_names_the_choices():
    right, left = _stance()
    with pytest.raises(Exception, match="DSP"):
        support_polygon("DPS-L", right, left)
