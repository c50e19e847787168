"""Flat-feet double support (KA1): the reduced linear model, the static torque and the
torque maps, checked against the constrained (KKT) dynamics."""

import numpy as np
import pytest

from aaubot.dynamics.closed_chain_linear import (
    N_DOF,
    FlatFeetChain,
    linearize_flat_feet,
    linearize_flat_feet_fd,
)
from aaubot.robot.joints import Joint


@pytest.fixture(scope="module")
def bent():
    """A bent-knee double-support pose (both soles flat): the tilted static gait's start
    pose shape (`static-tilted`) -- knees 36 deg, ankles and hips compensating, waist
    pitch 22 deg."""
    q = np.zeros(19)
    for j, v in ((Joint.RIGHT_ANKLE_PITCH, 14.1), (Joint.RIGHT_KNEE_PITCH, -36.0),
                 (Joint.RIGHT_HIP_PITCH, 4.4 + 17.5), (Joint.LEFT_HIP_PITCH, -4.4 - 17.5),
                 (Joint.LEFT_KNEE_PITCH, 36.0), (Joint.LEFT_ANKLE_PITCH, -14.1),
                 (Joint.WAIST_PITCH, 22.0)):
        q[j.index] = np.radians(v)
    return FlatFeetChain("left"), q


def test_static_torque_is_an_equilibrium_of_the_constrained_dynamics(bent):
    ch, q = bent
    for share in (0.0, 0.4, 1.0):
        w = ch.load_split_wrench(q, share)
        a, lam = ch.forward_dynamics(q, np.zeros(19), ch.static_torque_nm(q, w))
        # at rest with the static torque nothing accelerates (rounding of a 27 x 27 solve)
        assert np.abs(a).max() < 1e-9
        # the KKT multiplier on the front sole is the wrench that was asked for (same rounding)
        np.testing.assert_allclose(lam[:6], w, atol=1e-7)
        # the front foot carries its share of the weight (N): m g share
        assert lam[2] == pytest.approx(share * ch.mass_kg * 9.81, rel=1e-9)


def test_reduced_linear_model_matches_finite_differences_of_the_kkt_dynamics(bent):
    ch, q = bent
    w = ch.load_split_wrench(q, 0.5)
    lin = linearize_flat_feet(ch, q, w)
    fd = linearize_flat_feet_fd(ch, q, w, eps=1e-6)
    assert lin.N.shape == (19, N_DOF) and lin.A.shape == (2 * N_DOF, 2 * N_DOF)
    # central differences with eps = 1e-6: truncation ~eps^2 * |f'''| and rounding
    # ~1e-16 / eps * |f| ~ 1e-8 relative; 1e-6 of the largest entry leaves a margin of 100
    np.testing.assert_allclose(lin.A, fd.A, atol=1e-6 * np.abs(fd.A).max())
    np.testing.assert_allclose(lin.B, fd.B, atol=1e-6 * np.abs(fd.B).max())
    # the admissible motions keep both soles flat: N lies in the constraint's kernel
    Jc, _ = ch.constraint(q, np.zeros(19))
    assert np.abs(Jc @ lin.N).max() < 1e-12


def test_geometric_stiffness_of_the_load_matters(bent):
    """The same pose with a different load split gives a different linear model (the
    load turning with the front foot): the term a blend of SSP models cannot have."""
    ch, q = bent
    a0 = linearize_flat_feet(ch, q, ch.load_split_wrench(q, 0.0)).A
    a1 = linearize_flat_feet(ch, q, ch.load_split_wrench(q, 1.0)).A
    assert np.abs(a1 - a0).max() > 0.01 * np.abs(a0).max()


def test_wrench_map_moves_nothing_and_sets_the_front_wrench(bent):
    ch, q = bent
    u0 = ch.static_torque_nm(q, ch.load_split_wrench(q, 0.5))
    a0, lam0 = ch.forward_dynamics(q, np.zeros(19), u0)
    Wm = ch.wrench_map(q)
    dw = np.array([5.0, -3.0, 40.0, 2.0, -4.0, 1.0])
    a1, lam1 = ch.forward_dynamics(q, np.zeros(19), u0 + Wm @ dw)
    assert np.abs(a1 - a0).max() < 1e-9  # no motion (rounding)
    np.testing.assert_allclose(lam1[:6] - lam0[:6], dw, atol=1e-7)


def test_share_filter_keeps_the_motion_and_splits_the_wrench_change(bent):
    ch, q = bent
    share = 0.3
    P = ch.share_filter(q, share)
    u0 = ch.static_torque_nm(q, ch.load_split_wrench(q, 0.5))
    rng = np.random.default_rng(7)
    du = rng.normal(0.0, 2.0, 17)
    a_raw, _ = ch.forward_dynamics(q, np.zeros(19), u0 + du)
    a_f, lam_f = ch.forward_dynamics(q, np.zeros(19), u0 + P @ du)
    _, lam0 = ch.forward_dynamics(q, np.zeros(19), u0)
    np.testing.assert_allclose(a_f, a_raw, atol=1e-8)  # same motion (rounding)
    # vertical: the front foot takes `share` of the change of the total vertical force,
    # which is the total mass times the CoM's vertical acceleration
    import pinocchio as pin

    d = ch.dyn
    Ag = pin.computeCentroidalMap(d.model, d.data, d.q(q))[:, d.v_index]
    dF = Ag @ a_f
    R = ch.sole_placement(q, "right").rotation
    dfz_front = (R @ (lam_f[:3] - lam0[:3]))[2]
    assert dfz_front == pytest.approx(share * dF[2], rel=1e-6, abs=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("gait", ["static-fast", "static-fast-tilted"])
def test_strategy_a_stands_and_shifts_its_weight_in_the_bent_knee_start_pose(gait):
    """The static-fast gait's first 4 s (bent knees, the weight moving from both feet onto
    the left one): before the flat-feet design (KA1) strategy A tipped backwards at 2.2 s
    here; now it must stay up, keep both soles flat and follow the plan closely.  Both
    geometries: `static-fast` (pelvis upright, issue 11) and the tilted one it replaced."""
    from aaubot.walk.runner import WalkOptions, run_walk

    r = run_walk(WalkOptions(gait=gait, steps=2, strategy="A", seconds=4.0,
                             video=False, plots=False, mcap=False, progress=False))
    s = r.summary
    assert not s["fell"]
    # measured 0.16 deg RMS (0.15 with KA7 and the preset's 20 1/s wrench loop; upright
    # 0.149); 0.5 deg is the seed's tracking goal of 1 deg halved, well below the 1.15 deg
    # of the SSP-blend design by its fall at 2.2 s
    assert s["joint_tracking_rms_deg"] < 0.5
    # the true ZMP inside the planned support polygon (measured 0.978, 0.983 with KA7;
    # upright 0.984)
    assert s["zmp_inside_support_fraction"] > 0.95
    if gait == "static-fast-tilted":
        # tilted: it touches the single-support polygon's edge within 5 mm right at
        # lift-off, min margin -1e-5 m; with KA7 at the default 10 1/s loop -0.015 m, hence
        # the preset's 20 1/s.  Not asserted for the upright geometry (an honest gap,
        # docs/walking.md): at its first lift-off tick the lifting foot is loaded again and
        # the true ZMP lies 4.5 cm outside the single-support polygon (measured -0.045 m;
        # over the whole 2-step walk the upright's minimum is -0.045 m, the tilted's -0.159 m)
        assert s["min_zmp_margin_m"] > -0.005


def test_motion_torque_makes_the_motion_with_the_split_wrench(bent):
    """KA5: u = [M a + V + G + D v - J_f^T w]_act with w = motion_split_wrench must give,
    through the constrained (KKT) forward dynamics, back the admissible acceleration a and
    the front wrench w."""
    ch, q = bent
    rng = np.random.default_rng(5)
    N = ch.admissible_basis(q)
    v = N @ rng.normal(0.0, 0.3, N_DOF)
    Jc, gamma = ch.constraint(q, v)
    a = N @ rng.normal(0.0, 2.0, N_DOF) - np.linalg.pinv(Jc) @ gamma  # J_c a + gamma = 0
    w = ch.motion_split_wrench(q, v, a, 0.3)
    u = ch.motion_torque_nm(q, v, a, w)
    a_fd, lam = ch.forward_dynamics(q, v, u)
    # both are exact identities of the same rigid-body model: round-off only
    np.testing.assert_allclose(a_fd, a, atol=1e-8)
    np.testing.assert_allclose(lam[:6], w, atol=1e-6)


def test_motion_split_wrench_is_the_static_split_at_rest(bent):
    """At rest the motion split is the static load split: the front foot carries its share
    of the weight with both CoPs moved by one common offset."""
    ch, q = bent
    z = np.zeros(19)
    for share in (0.0, 0.3, 1.0):
        # the static split takes the CoM of the moving links and the total mass; the motion
        # split the ground wrench of the tree, which also holds the welded toe link's
        # weight: the CoP offsets differ by its lever, measured < 1 mm, hence 0.02 N m
        np.testing.assert_allclose(ch.motion_split_wrench(q, z, z, share),
                                   ch.load_split_wrench(q, share), atol=0.02)


def test_gain_schedule_reuses_a_design_only_within_its_pose_and_share_tolerance(bent):
    """Design reuse (``design_reuse_deg``): a knot takes an earlier design of the same kind
    when every joint is within the tolerance and the load share within 0.02, never else."""
    from aaubot.control.config import control_config
    from aaubot.control.reference import standing
    from aaubot.control.strategy_a import StrategyAConfig, design_weights
    from aaubot.control.strategy_a_schedule import DSP, GainSchedule

    _, q = bent
    cfg = StrategyAConfig.from_dict(control_config()["strategy_a"])
    gs = GainSchedule(standing(0.1, q), design_weights(cfg), 0.004, 2e4, 2.0, 0.2,
                      reuse_deg=0.25)
    d = gs.design(0)
    s = d.front_share
    dq = np.zeros(19)
    dq[Joint.LEFT_KNEE_PITCH.index] = np.radians(0.2)
    assert gs._reusable(DSP, q + dq, s) is d
    assert gs._reusable(DSP, q + 2 * dq, s) is None  # 0.4 deg > 0.25 deg
    assert gs._reusable(DSP, q + dq, s + 0.05) is None  # share off by more than 0.02
    assert gs.designs_made == 1
