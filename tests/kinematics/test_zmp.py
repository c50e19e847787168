"""ZMP from motion (seed eq. 2.7-2.8) against two independent computations."""

import numpy as np
import pytest

from aaubot.kinematics.batch import BatchKinematics
from aaubot.kinematics.model import RobotModel
from aaubot.kinematics.zmp import zmp_from_trajectory, zmp_pinocchio, zmp_rnea

ROBOT = RobotModel()
KIN = BatchKinematics()


def test_static_zmp_is_the_gcom():
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = ROBOT.q_on_support(rng.uniform(-0.3, 0.3, 19), "right")
        zero = np.zeros(ROBOT.model.nv)
        np.testing.assert_allclose(zmp_rnea(ROBOT, q, zero, zero), ROBOT.com_m(q)[:2],
                                   atol=1e-12)
        np.testing.assert_allclose(zmp_pinocchio(ROBOT, q, zero, zero), ROBOT.com_m(q)[:2],
                                   atol=1e-12)


def test_link_sum_equals_rnea_base_wrench():
    """Eq. 2.6 summed over links (rotational terms included) against the Newton-Euler base
    wrench of Pinocchio's RNEA for random states, base motion included: equal to rounding."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = ROBOT.q_on_support(rng.uniform(-0.5, 0.5, 19), "left")
        v = rng.normal(size=ROBOT.model.nv)
        a = 0.3 * rng.normal(size=ROBOT.model.nv)  # keep F_z > 0 (ground pushes)
        np.testing.assert_allclose(zmp_pinocchio(ROBOT, q, v, a), zmp_rnea(ROBOT, q, v, a),
                                   atol=1e-10)


def test_trajectory_finite_differences_match_rnea():
    """The batched finite-difference ZMP of a smooth joint motion (pelvis fixed in space)
    against RNEA with the analytic rates; 2 ms steps give O(h^2) errors below 0.1 mm."""
    rng = np.random.default_rng(2)
    t = np.arange(0.0, 1.0, 0.002)
    q0 = rng.uniform(-0.3, 0.3, 19)
    amp = rng.uniform(-0.1, 0.1, 19)
    w = 2 * np.pi
    qt = q0 + np.outer(np.sin(w * t), amp)
    z = zmp_from_trajectory(t, KIN.evaluate(qt), KIN)
    errs = []
    for k in range(5, len(t) - 5, 25):
        qd, qdd = amp * w * np.cos(w * t[k]), -amp * w**2 * np.sin(w * t[k])
        ref = zmp_rnea(ROBOT, ROBOT.q_pin(qt[k]), ROBOT.v_pin(qd), ROBOT.v_pin(qdd))
        errs.append(np.abs(z[k] - ref).max())
    assert max(errs) < 1e-4
    # and the dynamic ZMP really differs from the GCoM here (the test is not trivial)
    assert np.abs(z - KIN.evaluate(qt).gcom_m).max() > 1e-2


def test_flight_is_an_error():
    q = ROBOT.q_on_support(np.zeros(19), "right")
    a = np.zeros(ROBOT.model.nv)
    a[2] = -2 * 9.81  # base accelerating down faster than gravity: the ground would pull
    with pytest.raises(ValueError, match="F_z"):
        zmp_rnea(ROBOT, q, np.zeros(ROBOT.model.nv), a)
