"""Forward kinematics: the seed's link vectors, Pinocchio vs the batched numpy FK, CoM."""

import numpy as np
import pinocchio as pin
import pytest

from aaubot.kinematics.batch import BatchKinematics
from aaubot.kinematics.model import RobotModel
from aaubot.robot.joints import Joint

ROBOT = RobotModel()
KIN = BatchKinematics()
EXACT = 1e-12  # m: same arithmetic in double precision, only rounding differs


def test_zero_pose_matches_table_5_4_vector_sums():
    """SSP-R chain of Table 5.6 in the zero pose: the joints sit at the running sums of the
    Table 5.4 link vectors (a_15 from deviation D2)."""
    a = {2: (-0.113, 0, 0.122), 4: (0, 0, 0.370), 5: (0, 0, 0.311), 7: (-0.003, 0, 0.064),
         8: (0, 0.280, 0), 9: (0.003, 0, -0.064), 11: (0, 0, -0.311), 12: (0, 0, -0.370),
         14: (0.113, 0, -0.122)}
    expected, p = {1: np.zeros(3)}, np.zeros(3)
    for j in range(2, 15):
        p = p + np.array(a.get(j, (0, 0, 0)))
        expected[j] = p
    waist = expected[7] + np.array([0, 0.140, 0.030])
    expected[15] = waist
    expected[16] = expected[17] = waist + np.array([0, 0, 0.120])
    expected[18] = expected[17] + np.array([0.006, -0.280, 0.425])
    expected[19] = expected[17] + np.array([0.006, 0.280, 0.425])
    st = KIN.on_support(np.zeros(19), "right")
    for j, pos in expected.items():
        np.testing.assert_allclose(st.joint_position_m[0, j - 1], pos, atol=EXACT, err_msg=str(j))


def test_batch_fk_equals_pinocchio_on_random_configurations():
    rng = np.random.default_rng(1)
    Q = rng.uniform(-1.0, 1.0, size=(200, 19))  # beyond the limits too: FK is geometry only
    for support in ("right", "left"):
        st = KIN.on_support(Q, support)
        for i in range(0, 200, 7):
            q = ROBOT.q_on_support(Q[i], support)
            np.testing.assert_allclose(ROBOT.joint_positions_m(q), st.joint_position_m[i],
                                       atol=EXACT)
            np.testing.assert_allclose(ROBOT.com_m(q), st.com_m[i], atol=EXACT)
            sole = ROBOT.frame_pose(q, f"{support}_sole")
            np.testing.assert_allclose(sole.translation, 0.0, atol=EXACT)
            np.testing.assert_allclose(sole.rotation, np.eye(3), atol=EXACT)


def test_com_is_mass_weighted_mean_of_link_coms():
    """Seed eq. 2.1 written out against Pinocchio's centre of mass."""
    rng = np.random.default_rng(2)
    q = ROBOT.q_on_support(rng.uniform(-0.5, 0.5, 19), "left")
    ls = ROBOT.link_states(q)
    com = (ls.mass_kg[:, None] * ls.com_m).sum(0) / ls.mass_kg.sum()
    np.testing.assert_allclose(com, ROBOT.com_m(q), atol=EXACT)


def test_support_left_and_right_describe_the_same_body():
    """Relative geometry does not depend on which toe the chain starts from (Tables 5.6/5.7)."""
    rng = np.random.default_rng(3)
    Q = rng.uniform(-0.5, 0.5, size=(20, 19))
    r, l_ = KIN.on_support(Q, "right"), KIN.on_support(Q, "left")
    dr = r.joint_position_m - r.joint_position_m[:, :1]
    dl = l_.joint_position_m - l_.joint_position_m[:, :1]
    # Rotate the left-support picture into the right-support one through the sole frames.
    R = np.einsum("nij,nkj->nik", r.sole_rotation["left"], l_.sole_rotation["left"])
    np.testing.assert_allclose(np.einsum("nij,nkj->nki", R, dl), dr, atol=1e-12)


def test_link_velocities_and_accelerations_match_finite_differences():
    """Eq. 5.12: analytic CoM velocities/accelerations (Pinocchio) against central
    differences of the positions; h = 1e-4 s gives O(h^2) ~ 1e-8 relative error."""
    rng = np.random.default_rng(4)
    q0 = ROBOT.q_on_support(rng.uniform(-0.4, 0.4, 19), "right")
    v = rng.normal(size=ROBOT.model.nv)
    a = rng.normal(size=ROBOT.model.nv)

    def pos(t):
        return ROBOT.link_states(pin.integrate(ROBOT.model, q0, v * t + 0.5 * a * t * t)).com_m

    h = 1e-4
    ls = ROBOT.link_states(q0, v, a)
    np.testing.assert_allclose((pos(h) - pos(-h)) / (2 * h), ls.com_velocity_m_s, atol=1e-6)
    # The second difference of q(t) = q0 (+) (v t + a t^2/2) equals the classical acceleration
    # only where the Lie-group integration commutes; for the free-flyer with a rotating base
    # it does not exactly, so compare the joint-space part: fix the base.
    v[:6] = 0
    a[:6] = 0
    ls = ROBOT.link_states(q0, v, a)
    acc_fd = (pos(h) - 2 * pos(0) + pos(-h)) / h**2
    np.testing.assert_allclose(acc_fd, ls.com_acceleration_m_s2, atol=2e-4)  # h^2 * |d4p|


def test_joint_order_round_trip():
    rng = np.random.default_rng(5)
    qs = rng.normal(size=19)
    np.testing.assert_array_equal(ROBOT.seed_from_pin(ROBOT.q_pin(qs)), qs)
    q = ROBOT.q_pin(np.zeros(19))
    q[ROBOT.q_index[Joint.LEFT_KNEE_PITCH.index]] = 0.3
    assert pin.neutral(ROBOT.model).shape == q.shape
    assert ROBOT.model.names[ROBOT.joint_ids[Joint.LEFT_KNEE_PITCH.index]] == "left_knee_pitch"


def test_bad_configuration_shape_is_rejected():
    with pytest.raises(ValueError, match="19"):
        ROBOT.q_pin(np.zeros(17))
    with pytest.raises(ValueError, match="19"):
        KIN.evaluate(np.zeros((3, 18)))
