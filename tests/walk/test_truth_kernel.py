"""The compiled truth sample equals the list-based one bit for bit (same sums in the
same order; tests/sim/test_mjkernel.py has the contact forces themselves)."""

import dataclasses

import numpy as np
import pytest

from aaubot.sim import mjkernel
from aaubot.sim.robot import VirtualRobot, position_command
from aaubot.walk.truth import TruthObserver

pytestmark = pytest.mark.skipif(not mjkernel.AVAILABLE, reason="no compiled kernels")


def _fields(s):
    out = []
    for f in dataclasses.fields(s):
        v = getattr(s, f.name)
        if isinstance(v, dict):
            v = [np.concatenate([np.ravel(x) for x in val]) if isinstance(val, tuple)
                 else val for _, val in sorted(v.items())]
        out.append((f.name, v))
    return out


def test_kernel_truth_sample_equals_the_list_path(monkeypatch):
    robot = VirtualRobot()
    fast, slow = TruthObserver(robot), TruthObserver(robot)
    q = np.zeros(19)
    for k in range(60):  # lean on the right foot, then lift the left toe: phases change
        q[[3, 9]] = np.radians(min(k, 30) * 0.15)  # ankle roll both feet (sway)
        robot.write(position_command(q))
        robot.step()
        a = fast.sample()
        robot._fresh = False  # the same state, the same forward pass again
        with monkeypatch.context() as mp:
            mp.setattr(robot, "floor_contact_arrays", lambda: None)
            b = slow.sample()
        for (name, x), (_, y) in zip(_fields(a), _fields(b), strict=True):
            if isinstance(x, list):
                for u, v in zip(x, y, strict=True):
                    assert np.array_equal(u, v), name
            elif isinstance(x, np.ndarray) or x is None:
                assert (x is None and y is None) or np.array_equal(x, y), name
            else:
                assert x == y, name
    assert a.zmp_m is not None and sum(a.fz_n.values()) > 300.0  # standing: ~ its weight


def test_margin_recorder_gives_margin_in_phase_of_each_sample():
    """The walk keeps arrays, not samples, for its margins: the same numbers as
    margin_in_phase of the samples themselves (bit for bit: the same floats go in)."""
    from aaubot.dynamics.phases import SupportPhase
    from aaubot.walk.truth import MarginRecorder, margin_in_phase

    robot = VirtualRobot()
    truth = TruthObserver(robot)
    q = np.zeros(19)
    rec = MarginRecorder(40)
    expected = np.full(40, np.nan)
    phases = [SupportPhase.DSP_L, SupportPhase.SSP_R, SupportPhase.DSP_R_T]
    for k in range(40):
        q[[3, 9]] = np.radians(k * 0.1)
        robot.write(position_command(q))
        robot.step()
        s = truth.sample()
        phase = phases[k % 3]
        rec.record(k, s, phase)
        m = margin_in_phase(s, phase)
        expected[k] = np.nan if m is None else m
    got = np.full(40, np.nan)
    rec.margins_m(got)
    assert np.isfinite(expected).sum() == 40  # standing: every tick has a ZMP
    np.testing.assert_array_equal(got, expected)
