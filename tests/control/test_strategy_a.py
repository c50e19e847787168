"""Strategy A: full-model LQG with integral action on the flat-foot model (seed 7.2, K10)."""

import numpy as np
import pytest

from aaubot.control.config import control_config
from aaubot.control.strategy_a import MIRROR, SEED_Q, SEED_R, StrategyA
from aaubot.robot.joints import Joint


def test_mirror_is_an_involution_that_swaps_the_legs():
    assert np.array_equal(MIRROR[MIRROR], np.arange(19))
    assert Joint(int(MIRROR[Joint.RIGHT_KNEE_PITCH.index]) + 1) is Joint.LEFT_KNEE_PITCH
    assert Joint(int(MIRROR[Joint.RIGHT_SHOULDER_PITCH.index]) + 1) is Joint.LEFT_SHOULDER_PITCH
    assert MIRROR[Joint.WAIST_PITCH.index] == Joint.WAIST_PITCH.index


def test_seed_weights_are_eq_7_8_and_7_9():
    assert SEED_Q.shape == (38,) and SEED_R.shape == (19,)
    assert SEED_Q[0] == 330000 and SEED_Q[-1] == 16080 and SEED_R[9] == 2.5


@pytest.fixture(scope="module")
def controller():
    return StrategyA(control_config())


def test_both_support_controllers_are_stable_on_their_models(controller):
    for side in controller.sides.values():
        assert np.abs(side.closed_loop_poles).max() < 1.0
        assert side.L.shape == (17, 38) and side.Li.shape == (17, 17)


def test_the_two_sides_are_mirror_images(controller):
    """The SSP-L gains are the SSP-R gains with the legs swapped (same robot, mirrored)."""
    from aaubot.control.strategy_a import ACT

    L_r, L_l = controller.sides["right"].L, controller.sides["left"].L
    act = list(ACT)
    rows = [act.index(MIRROR[j]) for j in ACT]
    cols = np.concatenate([MIRROR, 19 + MIRROR])
    # roll/yaw joints change sign under the mirror; compare magnitudes of the diagonal
    d_r = np.abs(np.diag(L_r[:, ACT]))
    d_l = np.abs(np.diag(L_l[rows][:, cols][:, ACT]))
    np.testing.assert_allclose(d_l, d_r, rtol=0.02)  # the left/right CoM offsets differ a bit


@pytest.mark.slow
def test_free_robot_stands_under_strategy_a():
    from aaubot.walk.runner import WalkOptions, run_walk

    r = run_walk(WalkOptions(gait="stand", strategy="A", seconds=4.0, video=False,
                             progress=False))
    s = r.summary
    assert not s["fell"]
    e = np.degrees(np.abs(r.log.q_true[-1] - r.log.q_ref[-1]))
    # integral action: after 4 s every actuated joint within 0.5 deg of the zero pose
    # (the Coulomb friction of the gears leaves a small limit cycle, docs/control.md)
    from aaubot.robot.joints import ACTUATED

    assert e[[j.index for j in ACTUATED]].max() < 0.5
