"""Strategy A walking the dynamic gait (0.3 m/s, KA5-KA6, KA8): the inverse-dynamics
feed-forward and the stiffer single-support designs the dynamic preset selects."""

import pytest


@pytest.mark.slow
def test_strategy_a_walks_two_dynamic_steps_without_a_fall():
    """Two steps of the `dynamic` preset (0.3 m/s preview gait, upright pelvis, issue 11)
    with its controller settings: KA5/KA6 and the soft support ankle of KA8.  With the
    support ankle as stiff as the swing leg (`support_ankle_r_scale` 1) the stance foot's
    CoP jumped between heel and toe tick by tick and the 10-step walk fell after 5 steps
    (4.7 s), tracking 2.1 deg RMS over two steps; now the whole plan must be walked."""
    from aaubot.walk.runner import WalkOptions, run_walk

    r = run_walk(WalkOptions(gait="dynamic", steps=2, strategy="A", video=False,
                             plots=False, mcap=False, progress=False))
    s = r.summary
    assert not s["fell"]
    assert s["steps_completed"] == 2
    assert not s["details"]["supervisor_trips"]
    # measured 0.50 deg RMS / 3.6 deg max; 1 deg is the seed's tracking goal, well below
    # the 2.1 deg RMS of the two steps without KA8
    assert s["joint_tracking_rms_deg"] < 1.0
    # measured 0.93 (the ZMP sits on the sole edge at lift-off and touchdown); the 10-step
    # walk that fell without KA8: 0.77
    assert s["zmp_inside_support_fraction"] > 0.9


def test_strategy_a_walks_the_static_gaits_first_step_and_lands():
    """KA7: with the KA4 wrench loop on the front foot only, the root foot took the model's
    whole error after the first touchdown, unloaded, rolled 17 deg and the robot fell
    (`static` at 53.4 s; docs/control.md).  `static-fast` shows the same failure a quarter
    of the simulated time in: with ``dsp_force_loop_foot = "front"`` and
    ``liftoff_swing_integral = "keep"`` (before KA7) it fell at 10.94 s, after the first
    touchdown (8.0 s) and the next lift-off (10.0 s), with 1.69 deg RMS / 35.6 deg max
    (measured 2026-12-16 on the tilted geometry; on the upright one of issue 11 it falls at
    10.54 s, 2.35 / 41.3 deg, measured 2026-12-21: the test still fails without KA7).
    With KA7 the first step, its landing and the next lift-off must hold up to the second
    touchdown (13.0 s)."""
    from aaubot.walk.runner import WalkOptions, run_walk

    r = run_walk(WalkOptions(gait="static-fast", steps=2, strategy="A", seconds=13.5,
                             video=False, plots=False, mcap=False, progress=False))
    s = r.summary
    assert not s["fell"]
    assert s["steps_completed"] == 1
    # measured 0.240 deg RMS / 2.40 deg max (pelvis upright, issue 11; the tilted geometry
    # 0.272 / 2.31, the faster steps tracking looser than `static-tilted`'s 0.077 / 0.59:
    # docs/control.md has 0.33 / 2.3 over 4 steps); the run that fell had 1.69 / 35.6
    assert s["joint_tracking_rms_deg"] < 0.6
    assert s["joint_tracking_max_deg"] < 5.0


def test_root_wrench_moved_to_the_front_frame_sums_to_the_weight():
    """KA7's wrench transform on the virtual robot standing in the bent-knee start pose:
    front FTS wrench + the root's moved to the front sole frame = the whole floor wrench,
    i.e. the weight (F_z = m g) at the CoM's ground projection (the static split with the
    front share 1, :meth:`FlatFeetChain.load_split_wrench`)."""
    import numpy as np

    from aaubot.control.loop import ControlLoop
    from aaubot.control.supervisor import Supervisor, SupervisorConfig
    from aaubot.walk.config import build_tree
    from aaubot.walk.runner import (
        gait_preset_control,
        make_controller,
        make_robot,
        plan_reference,
    )

    tree = build_tree({}, gait_preset_control("static-fast"))
    ref, _ = plan_reference(tree, "static-fast", 2, 0.6)
    robot = make_robot("sim", tree, ref.q_rad[0])
    ctrl = make_controller("A", tree, ref.q_rad[0])
    ctrl.plan_ticks = 150  # the ticks run below: precompute no more of the 2-step plan
    loop = ControlLoop(robot, ctrl, Supervisor(SupervisorConfig.from_dict(
        tree["control"]["supervisor"])), ref)
    loop.reset()
    got = []

    def hook(k, snap, cmd):
        if k >= 100:  # after 0.4 s, settled
            body = ctrl.diag.body
            got.append(ctrl._front_wrench_measured(snap, body)
                       + ctrl._root_wrench_in_front_frame(snap, body))
        return False

    loop.run(ticks=150, on_tick=hook)
    robot.close()
    w = np.mean(got, axis=0)
    q = ref.q_rad[0].copy()
    q[[0, 13]] = 0.0
    w_total = ctrl.schedule.chain.load_split_wrench(q, 1.0)
    # measured: force within 0.4 N, moments within 0.5 N m (the robot settles with small
    # joint errors held by gear friction); 3 N / 1.5 N m leave room for that and still
    # catch a wrong lever: the root foot carries ~300 N at 0.16 m, ~50 N m
    np.testing.assert_allclose(w[:3], w_total[:3], atol=3.0)
    np.testing.assert_allclose(w[3:], w_total[3:], atol=1.5)


def test_precomputed_schedule_gives_the_online_ticks_bit_for_bit(monkeypatch):
    """Issue 12: the schedule and the reference-only part of each tick are made at plan
    time.  A walk from the plan must be the walk computed online, number for number, and
    the plan must hold every tick's design (none made while walking)."""
    import numpy as np

    from aaubot.control import strategy_a
    from aaubot.walk.runner import WalkOptions, run_walk

    # the ankle-roll step test: a reference without a gait plan to make (a short test)
    opts = WalkOptions(gait="step-2-5", strategy="A", seconds=0.2, video=False,
                       plots=False, mcap=False, progress=False, measure_bare_sim=False,
                       assignments={"control.strategy_a.dsp_model": "flat_feet"})
    strategy_a._PLANS.clear()
    planned = run_walk(opts).log
    plan = next(iter(strategy_a._PLANS.values()))[2]
    assert len(plan.designs) == 50  # 0.2 s at 4 ms: exactly the ticks the run takes
    strategy_a._PLANS.clear()
    monkeypatch.setattr(strategy_a.StrategyA, "_precompute", lambda self, tr: None)
    online = run_walk(opts).log
    for name in ("q_true", "q_meas", "cmd_current", "zmp_true"):
        assert np.array_equal(getattr(planned, name), getattr(online, name), equal_nan=True)
