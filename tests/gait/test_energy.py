"""Inverse dynamics with the support sole as contact: a static moment balance."""

import numpy as np
import pytest

from aaubot.gait.energy import joint_torques
from aaubot.gait.params import load_preset
from aaubot.gait.plan import build_task, plan_full
from aaubot.kinematics.batch import BatchKinematics
from aaubot.robot.description import GRAVITY_M_S2
from aaubot.robot.joints import Joint


def test_stance_ankle_torque_balances_gravity():
    """Quasi-static single support: the stance ankle-pitch torque carries the weight of
    every link above it, |tau| = |a . sum_k (c_k - p) x m_k g| with a the joint axis."""
    g = plan_full("static", steps=1, rate_hz=50.0, with_energy=False)
    e, s = g.evaluation, g.samples
    ssp = [k for k, sg in enumerate(g.task.segments) if sg.phase.seed_name == "SSP-L"][0]
    sg = g.task.segments[ssp]
    i = int(np.argmin(np.abs(e.time_s - 0.5 * (sg.start_s + sg.end_s))))
    sl = slice(i - 2, i + 3)
    tau, _ = joint_torques(e.time_s[sl], e.q_rad[sl, 0], s.pelvis_position_m[sl, 0],
                           s.pelvis_rotation[sl, 0], g.task.phases(e.time_s[sl]))
    kin = BatchKinematics()
    st = kin.evaluate(e.q_rad[i:i + 1, 0], s.pelvis_position_m[i:i + 1, 0],
                      s.pelvis_rotation[i:i + 1, 0])
    below = {kin.link_names.index(n) for n in ("left_ankle_cross", "left_foot", "left_toe_link")}
    j = Joint.LEFT_ANKLE_PITCH
    p = st.joint_position_m[0, j.index]
    link = kin.link_names.index("left_ankle_cross")  # the link the joint moves
    axis = st.link_rotation[0, link] @ kin.desc.joint(j).model_axis
    gvec = np.array([0.0, 0.0, -GRAVITY_M_S2])
    moment = sum(np.cross(st.link_com_m[0, k] - p, kin.mass[k] * gvec)
                 for k in range(len(kin.mass)) if k not in below)
    # 50 s cycle: accelerations ~1e-4 m/s^2 against g, so 1e-3 relative is ample
    assert abs(tau[2, j.index]) == pytest.approx(abs(axis @ moment), rel=1e-3)
    assert abs(axis @ moment) > 5.0  # a real lever arm, not a trivial zero


def test_standing_still_costs_no_energy():
    p = load_preset("static")
    plan = build_task(p, steps=0)
    t = np.linspace(0.0, p.hold_time_s * 0.9, 6)
    from aaubot.gait.energy import trajectory_energy_j
    from aaubot.gait.evaluate import Evaluator

    e = Evaluator().evaluate(plan, t)
    smp = plan.sample(t)
    E = trajectory_energy_j(t, e.q_rad[:, 0], smp.pelvis_position_m[:, 0],
                            smp.pelvis_rotation[:, 0], plan.phases(t))
    assert E == pytest.approx(0.0, abs=1e-9)
