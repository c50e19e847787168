"""Closed-form IK (seed 5.7) verified against FK, the seed's App. A.3 motions, and errors."""

import numpy as np
import pytest

from aaubot.errors import JointLimitError, UnreachableError
from aaubot.kinematics.batch import BatchKinematics
from aaubot.kinematics.ik import IKStatus, InverseKinematics
from aaubot.kinematics.ik_check import (
    NumericalIK,
    pose_errors,
    random_configurations,
    targets_from_q,
)
from aaubot.kinematics.rotations import rot_x, rot_y, rot_z
from aaubot.robot.joints import Joint

IK = InverseKinematics()
KIN = BatchKinematics()
TOL = 1e-9  # m and rad: the bound; the closed form is exact up to rounding (~1e-12)


@pytest.mark.parametrize("support", ["right", "left"])
def test_fk_of_ik_over_10000_random_reachable_poses(support):
    rng = np.random.default_rng(10 if support == "right" else 11)
    q = random_configurations(10_000, rng, IK)
    targets = targets_from_q(q, support)
    res = targets.solve(IK)
    assert res.ok.all()
    pos, rot = pose_errors(targets, res.q_rad)
    assert pos.max() <= TOL and rot.max() <= TOL
    # on the knee-forward branch the solution is unique: the angles come back too
    np.testing.assert_allclose(res.q_rad, q, atol=1e-9)


def _standing_targets(n):
    st = KIN.on_support(np.zeros(19), "right")
    k_torso = KIN.link_names.index("torso")
    rep = lambda a: np.repeat(a, n, axis=0)  # noqa: E731
    return (rep(st.link_position_m[:, 0]), rep(st.link_rotation[:, 0]),
            rep(st.sole_position_m["right"]), rep(st.sole_rotation["right"]),
            rep(st.sole_position_m["left"]), rep(st.sole_rotation["left"]),
            rep(st.link_rotation[:, k_torso]))


def _fk_error(pelvis_p, pelvis_R, rp, rR, lp, lR, q):
    st = KIN.evaluate(q, pelvis_p, pelvis_R)
    return max(np.abs(st.sole_position_m["right"] - rp).max(),
               np.abs(st.sole_position_m["left"] - lp).max(),
               np.abs(st.sole_rotation["right"] - rR).max(),
               np.abs(st.sole_rotation["left"] - lR).max())


def test_seed_a3_torso_translation():
    """App. A.3.1: the torso moved by (negative half) sine waves in x, then y, then z over
    5 s, from a crouch (knees bent: the zero pose has straight legs).  The seed reached
    0.6 mm; here FK(IK) must be exact to 1e-9.  The seed's IK had no joint limits and these
    amplitudes leave Table 5.3 (the hip pitch allows the thigh only 11 deg forward of the
    pelvis, which caps a crouch near 1 cm), so the batch flags rather than raises."""
    t = np.linspace(0, 5, 1251)
    pp, pR, rp, rR, lp, lR, tR = _standing_targets(len(t))
    pp = pp + np.array([0.0, 0.0, -0.06])  # crouch 6 cm
    dip = -0.03 * np.abs(np.sin(3 * np.pi * t / 5))  # three negative half-waves
    axis = np.minimum((3 * t / 5).astype(int), 2)
    pp = pp.copy()
    pp[np.arange(len(t)), axis] += dip
    res = IK.solve(pp, pR, rp, rR, lp, lR, tR, check=False)
    assert set(np.unique(res.status)) <= {IKStatus.OK, IKStatus.JOINT_LIMIT}  # all reachable
    assert _fk_error(pp, pR, rp, rR, lp, lR, res.q_rad) <= TOL
    # Within Table 5.3 the same motion works at 4 mm amplitude from a 4 mm crouch.
    base_small = _standing_targets(len(t))[0] + np.array([0.0, 0.0, -0.004])
    small = base_small.copy()
    small[np.arange(len(t)), axis] += dip * (0.004 / 0.03)
    res = IK.solve(small, pR, rp, rR, lp, lR, tR)  # raises on any limit violation
    assert _fk_error(small, pR, rp, rR, lp, lR, res.q_rad) <= TOL


def test_seed_a3_hip_rotation():
    """App. A.3.2: the pelvis rotated about x, then y, then z (5 degrees), torso kept upright
    by the waist joints; every sample reachable and exact to 1e-9 (limits flagged, as
    above: the waist pitch allows the torso only 1 deg backward of the pelvis)."""
    t = np.linspace(0, 6, 1501)
    pp, pR, rp, rR, lp, lR, tR = _standing_targets(len(t))
    pp = pp + np.array([0.0, 0.0, -0.06])
    ang = np.radians(5) * np.sin(np.pi * t / 2) ** 2
    which = np.minimum((t / 2).astype(int), 2)
    R = np.where((which == 0)[:, None, None], rot_x(ang),
                 np.where((which == 1)[:, None, None], rot_y(ang), rot_z(ang)))
    res = IK.solve(pp, R @ pR, rp, rR, lp, lR, tR, check=False)
    assert set(np.unique(res.status)) <= {IKStatus.OK, IKStatus.JOINT_LIMIT}
    assert _fk_error(pp, R @ pR, rp, rR, lp, lR, res.q_rad) <= TOL
    # the torso stays upright: the waist compensates the pelvis rotation
    k_torso = KIN.link_names.index("torso")
    st = KIN.evaluate(res.q_rad, pp, R @ pR)
    np.testing.assert_allclose(st.link_rotation[:, k_torso], tR, atol=TOL)


def test_out_of_reach_raises_and_batch_flags():
    pp, pR, rp, rR, lp, lR, tR = _standing_targets(3)
    pp = pp.copy()
    pp[1, 2] += 0.05  # pelvis 5 cm above the stretched legs
    pp[2, 2] -= 0.675  # hip centres at ankle height: closer than |L_t - L_s| = 5.9 cm
    with pytest.raises(UnreachableError, match="pose 1: right leg target is out of reach: too far"):
        IK.solve(pp, pR, rp, rR, lp, lR, tR)
    res = IK.solve(pp, pR, rp, rR, lp, lR, tR, check=False)
    assert list(res.status) == [IKStatus.OK, IKStatus.TOO_FAR, IKStatus.TOO_CLOSE]
    assert np.isfinite(res.q_rad).all()  # never NaN, flagged instead


def test_joint_limit_violation_names_the_joint():
    pp, pR, rp, rR, lp, lR, tR = _standing_targets(1)
    lp = lp + np.array([0.25, 0.0, 0.05])  # left foot far forward: thigh swings > 11 deg
    with pytest.raises(JointLimitError, match=r"joint 9 \(left_hip_pitch\).*Table 5.3"):
        IK.solve(pp, pR, rp, rR, lp, lR, tR)
    res = IK.solve(pp, pR, rp, rR, lp, lR, tR, check=False)
    assert res.status[0] == IKStatus.JOINT_LIMIT and res.violated_joint[0] == 9
    assert "left_hip_pitch" in res.describe(0)


def test_numerical_ik_reaches_the_same_targets():
    """The baseline of `aaubot bench ik` really solves the problem (to 1e-9)."""
    rng = np.random.default_rng(3)
    q = random_configurations(5, rng, IK)
    targets = targets_from_q(q)
    q_num = NumericalIK().solve(targets)
    pos, rot = pose_errors(targets, q_num)
    assert pos.max() <= TOL and rot.max() <= TOL


def test_waist_and_arms_pass_through():
    pp, pR, rp, rR, lp, lR, tR = _standing_targets(1)
    torso = tR @ rot_z(0.2) @ rot_y(0.3) @ rot_x(-0.1)
    res = IK.solve(pp, pR, rp, rR, lp, lR, torso, arms_rad=(-0.4, 0.05))
    q = res.q_rad[0]
    assert q[Joint.WAIST_YAW.index] == pytest.approx(0.2, abs=1e-12)
    assert q[Joint.WAIST_PITCH.index] == pytest.approx(0.3, abs=1e-12)
    assert q[Joint.WAIST_ROLL.index] == pytest.approx(-0.1, abs=1e-12)
    assert q[Joint.RIGHT_SHOULDER_PITCH.index] == -0.4
