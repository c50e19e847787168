"""Strategy A walking the dynamic gait (0.3 m/s, KA5-KA6): the inverse-dynamics
feed-forward and the stiffer single-support designs the dynamic preset selects."""

import pytest


@pytest.mark.slow
def test_strategy_a_walks_two_dynamic_steps_without_a_fall():
    """Two steps of the dynamic preset with its controller settings.  Before KA5/KA6
    (static feed-forward, R x 1) this fell at 5.2 s with the swing ankle 7 deg behind
    (joint RMS 2.4 deg); now the whole plan (5.8 s) must be walked."""
    from aaubot.walk.runner import WalkOptions, run_walk

    r = run_walk(WalkOptions(gait="dynamic", steps=2, strategy="A", video=False, plots=False,
                             mcap=False, progress=False))
    s = r.summary
    assert not s["fell"]
    assert s["steps_completed"] == 2
    # measured 0.44 deg RMS / 4.1 deg max; 1 deg is the seed's tracking goal, and well
    # below the 2.4 deg RMS of the run that fell
    assert s["joint_tracking_rms_deg"] < 1.0
    # measured 0.93 (the ZMP sits on the sole edge at lift-off and touchdown); the fall
    # before had 0.89 up to its fall
    assert s["zmp_inside_support_fraction"] > 0.9
