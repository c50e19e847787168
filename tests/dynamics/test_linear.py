"""Linear model for control design (seed eq. 5.29-5.30, 7.1-7.5) and its CLI."""

import json

import numpy as np
import pytest
from scipy.signal import cont2discrete

from aaubot.cli import main
from aaubot.dynamics.linear import (
    SAMPLE_TIME_S,
    linearize,
    linearize_finite_difference,
    pbh_rank,
    plot_pole_map,
    zoh,
)
from aaubot.dynamics.rigid import pinned_toe_dynamics
from aaubot.errors import ConfigError
from aaubot.robot.joints import Joint


@pytest.mark.parametrize("side", ["right", "left"])
def test_structure_of_eq_5_29_5_30(side):
    lin = linearize(side)
    assert lin.A.shape == (38, 38) and lin.B.shape == (38, 17) and lin.C.shape == (19, 38)
    np.testing.assert_array_equal(lin.A[:19, :19], 0)
    np.testing.assert_array_equal(lin.A[:19, 19:], np.eye(19))
    np.testing.assert_array_equal(lin.B[:19], 0)
    np.testing.assert_array_equal(lin.C, np.hstack([np.eye(19), np.zeros((19, 19))]))
    np.testing.assert_array_equal(lin.D, 0)
    assert lin.sample_time_s == SAMPLE_TIME_S == 0.004  # eq. 7.5
    # B = M^-1 on the actuated columns: the lower block of B with all 19 inputs is M^-1
    lin19 = linearize(side, inputs="all")
    M = pinned_toe_dynamics(side).mass_matrix(np.zeros(19))
    np.testing.assert_allclose(lin19.B[19:] @ M, np.eye(19), atol=1e-9)
    # with all 19 torques the gravity-compensated zero pose is an equilibrium
    assert np.abs(lin19.drift).max() < 1e-9
    # with 17 the passive toes tip: the drift is not zero (reported, as linmod drops it)
    assert np.abs(lin.drift[19 + Joint.RIGHT_TOE.index]).max() > 0.1 or \
        np.abs(lin.drift[19 + Joint.LEFT_TOE.index]).max() > 0.1


@pytest.mark.parametrize("side", ["right", "left"])
def test_analytical_derivatives_match_finite_differences(side):
    rng = np.random.default_rng(7)
    th0 = rng.uniform(-0.3, 0.3, 19)
    thd0 = rng.uniform(-0.5, 0.5, 19)
    lin = linearize(side, theta0=th0, theta_dot0=thd0)
    fd = linearize_finite_difference(side, theta0=th0, theta_dot0=thd0)
    # central differences at eps = 1e-6: truncation ~eps^2 f''' and rounding ~1e-16 |f| /
    # eps leave ~1e-7 absolute on entries up to ~1e5 (the light swing toe)
    np.testing.assert_allclose(lin.A, fd.A, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(lin.B, fd.B, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(lin.drift, fd.drift, rtol=1e-12, atol=1e-9)


def test_zoh_matches_scipy_and_poles_map_by_exp():
    lin = linearize("right")
    Ad, Bd, *_ = cont2discrete((lin.A, lin.B, lin.C, lin.D), lin.sample_time_s, method="zoh")
    # both are matrix exponentials; 1e-9 absorbs their different scaling-and-squaring paths
    np.testing.assert_allclose(lin.Ad, Ad, atol=1e-9)
    np.testing.assert_allclose(lin.Bd, Bd, atol=1e-9)
    zc = np.sort_complex(np.exp(lin.poles() * lin.sample_time_s))
    zd = np.sort_complex(lin.discrete_poles())
    np.testing.assert_allclose(zd, zc, atol=1e-8)


def test_pbh_rank_detects_an_uncontrollable_and_an_unobservable_mode():
    A = np.diag([1.0, -2.0, 3.0])
    B = np.array([[1.0], [1.0], [0.0]])  # mode 3 not reachable
    C = np.array([[0.0, 1.0, 1.0]])  # mode 1 not seen
    assert pbh_rank(A, B, "controllability") == 2
    assert pbh_rank(A, C, "observability") == 2
    assert pbh_rank(A, np.ones((3, 1)), "controllability") == 3


@pytest.mark.parametrize("side", ["right", "left"])
def test_ranks_and_unstable_modes_eq_7_2_7_4(side):
    lin = linearize(side)
    # seed eq. 7.2 and 7.4: full rank 38
    assert lin.controllable_rank() == 38
    assert lin.observable_rank() == 38
    # the torque-driven robot on a pinned toe falls: some modes are unstable, and ZOH maps
    # them outside the unit circle
    n = lin.unstable_modes()
    assert n > 0
    assert int(np.sum(np.abs(lin.discrete_poles()) > 1 + 1e-12)) == n


def test_left_and_right_models_are_mirror_images():
    r, left = linearize("right"), linearize("left")
    # the legs are mirror images, but the waist body's CoM is not (Table 5.4 b16 has
    # y = -0.038 m): the unstable poles agree to a few per cent, not exactly
    pr = np.sort(r.poles().real)[-11:]
    pl = np.sort(left.poles().real)[-11:]
    np.testing.assert_allclose(pr, pl, rtol=0.05)


def test_pole_map_plot(tmp_path):
    lin = linearize("right")
    for discrete in (False, True):
        path = tmp_path / f"poles_{discrete}.png"
        plot_pole_map(lin, path, discrete=discrete)
        assert path.stat().st_size > 5000


@pytest.mark.parametrize("side", ["right", "left"])
def test_cli_linearize_json(side, capsys):
    assert main(["model", "linearize", "--support", side, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["states"] == 38 and doc["inputs"] == 17 and doc["outputs"] == 19
    assert doc["controllable_rank"] == 38 and doc["observable_rank"] == 38
    assert doc["unstable_modes"] == linearize(side).unstable_modes()
    assert doc["sample_time_s"] == 0.004


def test_cli_errors(capsys):
    with pytest.raises(SystemExit):
        main(["model", "linearize", "--support", "middle"])
    with pytest.raises(ConfigError, match="inputs"):
        linearize("right", inputs="some")
    with pytest.raises(ConfigError, match="sample time"):
        linearize("right", sample_time_s=0.0)
    assert zoh(np.zeros((1, 1)), np.ones((1, 1)), 0.5)[1][0, 0] == pytest.approx(0.5)
