"""Friction feasibility of gait plans (evaluate.py module docstring, deviation G14)."""

import numpy as np
import pinocchio as pin

from aaubot.gait.evaluate import Evaluator, sole_twist_radius_m
from aaubot.gait.plan import plan_full
from aaubot.kinematics.batch import BatchKinematics
from aaubot.kinematics.model import RobotModel
from aaubot.robot.description import default_description
from aaubot.robot.mjcf import FRICTION_MU

ROBOT = RobotModel()
KIN = BatchKinematics()
EV = Evaluator()


def test_twist_radius_closed_form_matches_the_area_mean():
    """The closed-form mean distance of the sole rectangle from its centre against a dense
    grid average (2001 x 801 midpoints: discretisation error ~1e-7 m, tolerance 1e-5 m)."""
    f = default_description().foot
    a = 0.5 * (f.toe_joint_m[0] + f.toe_length_m - f.heel_x_m)
    b = 0.5 * f.sole_width_m
    nx, ny = 2001, 801
    x = (np.arange(nx) + 0.5) / nx * 2 * a - a
    y = (np.arange(ny) + 0.5) / ny * 2 * b - b
    grid = np.hypot(*np.meshgrid(x, y)).mean()
    assert abs(sole_twist_radius_m(default_description()) - grid) < 1e-5
    # limit case: a square of half side s has r_eff = s (sqrt 2 + ln(1 + sqrt 2)) / 3
    s = 0.1
    sq = default_description().foot.__class__(
        toe_joint_m=(s, 0.0, 0.0), heel_x_m=-s, sole_width_m=2 * s, toe_length_m=0.0,
        plate_thickness_m=f.plate_thickness_m)
    desc = type("D", (), {"foot": sq})()
    assert abs(sole_twist_radius_m(desc) - s * (np.sqrt(2) + np.log(1 + np.sqrt(2))) / 3) < 1e-12


def _rnea_slide_twist(q, v, a):
    """|F_xy| / F_z and |tau_z| / F_z about the ZMP from Pinocchio's RNEA base wrench (the
    independent method: what the ground must supply to an unsupported robot)."""
    tau = pin.rnea(ROBOT.model, ROBOT.data, q, v, a)
    f = pin.XYZQUATToSE3(q[:7]).act(pin.Force(tau[:6]))
    F, M = f.linear, f.angular
    zx, zy = -M[1] / F[2], M[0] / F[2]
    tau_z = M[2] - (zx * F[1] - zy * F[0])
    return np.hypot(F[0], F[1]) / F[2], abs(tau_z) / F[2]


def test_slide_and_twist_match_rnea_on_a_swinging_motion():
    """The evaluator's finite-difference wrench (2 ms samples) against RNEA with analytic
    rates on a smooth whole-body swing (pelvis fixed): O(h^2) errors, below 1e-4 in the
    force ratio and 1e-4 m in the moment ratio.  Non-trivial: the motion needs a free moment
    of several mm x F_z and a friction ratio of a few percent."""
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 1.0, 0.002)
    q0 = rng.uniform(-0.3, 0.3, 19)
    amp = rng.uniform(-0.15, 0.15, 19)
    w = 2 * np.pi * 1.5
    qt = q0 + np.outer(np.sin(w * t), amp)
    st = KIN.evaluate(qt)
    _, slide, twist = EV.zmp_and_wrench(t, st.link_com_m[:, None], st.link_rotation[:, None])
    got, want = [], []
    for k in range(5, len(t) - 5, 25):
        qd, qdd = amp * w * np.cos(w * t[k]), -amp * w ** 2 * np.sin(w * t[k])
        want.append(_rnea_slide_twist(ROBOT.q_pin(qt[k]), ROBOT.v_pin(qd), ROBOT.v_pin(qdd)))
        got.append((slide[k, 0], twist[k, 0]))
    got, want = np.array(got), np.array(want)
    np.testing.assert_allclose(got, want, atol=1e-4)
    assert want[:, 0].max() > 0.02 and want[:, 1].max() > 0.003


def test_slow_static_gait_needs_almost_no_friction():
    """Limit case: the 29 s static-fast walk moves slowly, so |F_xy| / F_z ~ a / g and the
    free moment are tiny: far below the seed's mu = 0.5 (eq. D.16)."""
    e = plan_full("static-fast", steps=2, with_energy=False).evaluation
    assert e.max_friction_required[0] < 0.05
    assert e.friction_ok[0] and e.friction_mu == FRICTION_MU


def test_fast_yawing_gait_is_refused_for_friction():
    """The 0.4 m/s preview gait of the first speed search (pelvis yaw +-9.3 deg every
    0.35 s step) needs a free moment of ~39 N m on one foot: beyond what mu = 0.5 gives a
    0.305 x 0.111 m sole (0.5 x 680 N x 0.085 m ~ 29 N m), so it is infeasible, and says so."""
    over = {"step_length_m": 0.28, "cycle_time_s": 0.7, "torso_height_max_m": 0.9799,
            "pelvis_yaw_deg": 9.3411, "foot_separation_m": 0.1921,
            "ankle_height_max_m": 0.1399, "arm_amplitude_deg": 10.3456,
            "pelvis_pitch_deg": -20.8242, "torso_pitch_deg": 6.1488, "pelvis_roll_deg": 5.4883,
            "swing_inset_m": 0.0467, "max_length_fraction": 0.373, "zmp_x_offset_m": -0.043,
            "swing_pitch_deg": 0.7311}
    e = plan_full("dynamic", steps=2, overrides=over, with_energy=False).evaluation
    assert e.max_friction_required[0] > 0.6  # measured 0.65
    assert not e.friction_ok[0] and not e.feasible[0]
    assert "friction" in e.reason(0)


def test_gait_plan_strict_exits_1_for_an_infeasible_plan(tmp_path, capsys):
    """`gait plan` writes an infeasible plan and warns on stderr; `--strict` makes it exit 1
    (seed-static breaks Table 5.3 by design: it reproduces the seed's Table 6.4 problem)."""
    from aaubot.cli import main

    args = ["gait", "plan", "--preset", "seed-static", "--steps", "0", "--no-plots",
            "--no-energy", "-o", str(tmp_path / "p.csv")]
    assert main(args) == 0
    assert "infeasible" in capsys.readouterr().err and (tmp_path / "p.csv").is_file()
    assert main(args + ["--strict"]) == 1
    assert main(["gait", "plan", "--preset", "static-fast", "--steps", "0", "--no-plots",
                 "--no-energy", "--strict", "-o", str(tmp_path / "q.csv")]) == 0
