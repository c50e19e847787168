"""Phase observer of seed eq. 7.42 with hysteresis and dwell (K6)."""

import numpy as np

from aaubot.control.estimation import BodyState, FootState
from aaubot.control.phase_observer import PhaseObserver, PhaseObserverConfig
from aaubot.dynamics.phase_estimator import Band
from aaubot.dynamics.phases import SupportPhase as P


def body(fz_r, fz_l, x_r=0.0, x_l=0.0, pitch_r=0.0, pitch_l=0.0, toe_r=0.0, toe_l=0.0):
    def foot(x, y, pitch, toe, fz):
        return FootState(np.array([x, y, 0.0]), np.eye(3), np.zeros(3), np.zeros(3), pitch,
                         toe, fz)

    return BodyState(np.eye(3), np.zeros(3), np.eye(3),
                     {"right": foot(x_r, -0.08, pitch_r, toe_r, fz_r),
                      "left": foot(x_l, 0.08, pitch_l, toe_l, fz_l)}, "left")


def run(obs, samples):
    return [obs.update(s) for s in samples]


def test_each_phase_of_eq_7_42():
    cfg = PhaseObserverConfig(min_dwell=1)
    cases = [
        (body(0, 600), P.SSP_L), (body(600, 0), P.SSP_R),
        (body(0, 600, toe_l=-0.2, pitch_l=0.2), P.SSP_L_T),
        (body(600, 0, toe_r=-0.2, pitch_r=0.2), P.SSP_R_T),
        (body(300, 300, x_r=-0.2), P.DSP_R),  # right foot behind: rear = right
        (body(300, 300, x_l=-0.2), P.DSP_L),
        (body(300, 300, x_r=-0.2, toe_r=-0.2, pitch_r=0.2), P.DSP_R_T),
        (body(300, 300, x_r=-0.2, toe_r=-0.2, pitch_r=0.2, pitch_l=-0.2), P.DSP_R_TH),
        (body(300, 300, x_l=-0.2, toe_l=-0.2, pitch_l=0.2), P.DSP_L_T),
        (body(300, 300, x_l=-0.2, toe_l=-0.2, pitch_l=0.2, pitch_r=-0.2), P.DSP_L_TH),
    ]
    for b, expected in cases:
        obs = PhaseObserver(cfg, P.DSP_L)
        assert run(obs, [b, b, b])[-1] is expected, expected


def test_hysteresis_band_stops_chattering():
    # the right foot's load wanders between the two thresholds (30 .. 60 N): once loaded
    # it stays loaded until it drops below 30 N
    obs = PhaseObserver(PhaseObserverConfig(load_n=Band(60, 30), min_dwell=1), P.DSP_L)
    loads = [300, 50, 35, 55, 40, 31]
    phases = run(obs, [body(f, 600) for f in loads])
    assert all(p is P.DSP_L for p in phases)
    assert obs.update(body(20, 600)) is P.SSP_L


def test_dwell_ignores_a_one_tick_blip():
    obs = PhaseObserver(PhaseObserverConfig(min_dwell=3), P.DSP_L)
    seq = [body(300, 300)] * 3 + [body(0, 600)] + [body(300, 300)] * 3
    assert set(run(obs, seq)) == {P.DSP_L}
    seq = [body(0, 600)] * 3
    assert run(obs, seq)[-1] is P.SSP_L  # taken on the third tick in a row


def test_rear_foot_held_while_the_feet_are_side_by_side():
    obs = PhaseObserver(PhaseObserverConfig(min_dwell=1), P.DSP_R)
    assert obs.update(body(300, 300, x_r=0.0, x_l=0.01)) is P.DSP_R  # within the margin
    assert obs.update(body(300, 300, x_r=0.05, x_l=0.0)) is P.DSP_L  # right now ahead


def test_no_foot_loaded_holds_the_phase():
    obs = PhaseObserver(PhaseObserverConfig(min_dwell=1), P.SSP_R)
    assert obs.update(body(0, 0)) is P.SSP_R
