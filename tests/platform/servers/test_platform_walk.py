"""The walking controllers through the emulated platform against the same run in process.

``aaubot walk --backend platform --emulate`` with the DEFAULT configuration: strategy B
mixes amplifier modes per motor (posture masters in velocity mode, the second motors of
the dual joints and the torso joints 16, 17 in current mode; P1), strategy A commands
current on every motor.  The platform runs lockstep, so the two runs see the same physics,
noise and timing; they differ only by the integers the wire carries:

* encoders: the emulated EPOS count from joint zero in whole quadcounts, the in-process
  encoders from the start pose: a constant offset below 0.5 qc per joint, plus 0.5 qc
  rounding of each reading;
* set-points: whole rpm (velocity), whole mA (current), whole qc (position);
* FTS amplifier counts (16 bit) and IMU floats (32 bit) on the serial paths.

The tolerances below follow from what these perturbations can do to each loop (not from
the measured differences, which docs/platform.md reports).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from aaubot.control.loop import ControlLoop
from aaubot.control.supervisor import Supervisor, SupervisorConfig
from aaubot.control.torso import TORSO_JOINTS, TorsoController
from aaubot.robot.description import MOTORS, default_description
from aaubot.robot.joints import Joint
from aaubot.robotio.interface import AmplifierMode
from aaubot.sim.amplifier import COUNTS_PER_TURN
from aaubot.walk.config import build_tree
from aaubot.walk.runner import make_controller, make_robot, plan_reference

pytestmark = pytest.mark.slow

G_M_S2 = 9.81  # D11


def _run(backend: str, strategy: str, gait: str, seconds: float,
         assignments: dict | None = None) -> dict:
    """One closed-loop run as `aaubot walk` builds it (default configuration unless
    ``assignments``)."""
    tree = build_tree(assignments or {})
    ref, _ = plan_reference(tree, gait, 4, seconds)
    ticks = int(round(seconds / ref.period_s))
    robot = make_robot(backend, tree, ref.q_rad[0], emulate=True)
    controller = make_controller(strategy, tree, ref.q_rad[0])
    supervisor = Supervisor(SupervisorConfig.from_dict(tree["control"]["supervisor"]))
    loop = ControlLoop(robot, controller, supervisor, ref)
    loop.reset()
    q, modes = [], []

    def hook(k, snap, cmd) -> bool:
        q.append(snap.joint_position_rad.copy())
        modes.append(np.asarray(cmd.mode).copy())
        return False

    t0 = time.perf_counter()
    try:
        loop.run(ticks=ticks, on_tick=hook)
        wall = time.perf_counter() - t0
        if backend == "sim":
            base = robot.ground_truth().base_position_m
        else:
            deadline = time.monotonic() + 5.0  # the stand-in's view: its ground truth
            while int((emu := robot.handle.emulation())["steps"]) < ticks and \
                    time.monotonic() < deadline:
                time.sleep(0.005)
            assert int(emu["steps"]) == ticks  # one virtual-robot step per command
            base = emu["base_position_m"].copy()
    finally:
        robot.close()
    return {"q": np.array(q), "modes": np.array(modes), "base": np.asarray(base),
            "trips": list(supervisor.log), "wall_s": wall, "tree": tree}


def _diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per joint max |a - b| over the run; the passive toes (no encoder: NaN in both) 0; a
    NaN on one side only stays NaN and fails every comparison."""
    d = np.where(np.isnan(a) & np.isnan(b), 0.0, np.abs(a - b))
    return d.max(axis=0)


def _qc_rad(joint: Joint) -> float:
    """One encoder quadcount at the joint: 2 pi / (8192 G) (seed 3.3, Table 5.2)."""
    return 2 * math.pi / (COUNTS_PER_TURN * default_description().joint(joint).gear_ratio)


@pytest.fixture(scope="module")
def strategy_b():
    return _run("sim", "B", "static-fast", 2.0), _run("platform", "B", "static-fast", 2.0)


def test_default_strategy_b_walks_through_the_platform_with_mixed_modes(strategy_b):
    sim, plat = strategy_b
    assert len(plat["q"]) == len(sim["q"]) == 500
    assert plat["trips"] == [] and sim["trips"] == []  # no safe state on either
    used = set(np.unique(plat["modes"]).tolist())
    assert used == {int(AmplifierMode.VELOCITY), int(AmplifierMode.CURRENT)}
    np.testing.assert_array_equal(plat["modes"], sim["modes"])


def _quantisation_bounds(tree: dict) -> tuple[dict, float]:
    """Per joint, how far the platform and in-process runs of the default strategy B may
    drift apart (rad), and the bound on the base (m); the reasoning is inline."""
    desc = default_description()
    # Torso joints 16, 17 (current mode, LQG without integral action, K9) stop where the
    # gear's Coulomb friction tau_c (D9) balances the loop: anywhere within
    # +-tau_c / (K - m g |b|) of the reference (K the LQR's angle gain, m g |b| the
    # torso's gravity softening, eq. 7.28).  The quantisation perturbs where in that band
    # each run sticks, so the two runs can differ by the band's full width.
    torso = TorsoController(tree["torso"], float(tree["loop"]["period_s"]))
    m, b = torso.model.mass_kg, torso.model.com_distance_m
    bound = {}
    for k, j in enumerate(TORSO_JOINTS):
        stiffness = torso.design.L[k, k] - m * G_M_S2 * b
        bound[j] = 2 * desc.joint(j).coulomb_friction_nm / stiffness
    band = max(bound.values())
    # Posture joints (velocity cascade: an integrating velocity PI, no dead band): the
    # reading offset and rounding (<= 1 qc), the velocity set-point rounding 0.5 rpm over
    # the cascade's position gain (control.posture.velocity_loop_gain_per_s), and the load
    # the torso's band can move onto the joint, m g |b| x (width), over the cascade's
    # stiffness K_loop x kp_v x K_T G^2 (motor 1 alone, control.amplifier).
    k_loop = float(tree["posture"]["velocity_loop_gain_per_s"])
    kp_v = float(tree["amplifier"]["velocity_kp_a_per_rad_s"])
    d_tau = m * G_M_S2 * b * band
    for j in Joint:
        spec = desc.joint(j)
        if spec.gear_ratio is None or j in TORSO_JOINTS:
            continue
        g = spec.gear_ratio
        stiffness = k_loop * kp_v * MOTORS[spec.motor].torque_constant_nm_per_a * g * g
        bound[j] = _qc_rad(j) + 0.5 * (2 * math.pi / 60) / (g * k_loop) + d_tau / stiffness
    # the base: the torso's band moves the whole-body CoM by at most (m / M) |b| x width
    total = sum(lk.inertial.mass_kg for lk in desc.links)
    return bound, m / total * b * band


def test_default_strategy_b_matches_in_process_within_the_wire_quantisation(strategy_b):
    sim, plat = strategy_b
    bound, base_bound = _quantisation_bounds(sim["tree"]["control"])
    diff = _diff(plat["q"], sim["q"])
    for j, b in bound.items():
        assert diff[j.index] <= b, (j, diff[j.index], b)
    assert np.linalg.norm(plat["base"] - sim["base"]) <= base_bound


@pytest.fixture(scope="module")
def strategy_a():
    # strategy A as the walking gaits configure it (flat-feet double support, KA1): it
    # stands still from the first tick, so what differs is the wire alone.  With the
    # standing tests' default (the eq. 5.31 blend) the zero pose starts with a slow
    # transient (right ankle roll out to 1.6 deg and back over ~2 s) that amplifies the
    # quantisation into several qc; there the claim below would not hold yet.
    over = {"control.strategy_a.dsp_model": "flat_feet"}
    return _run("sim", "A", "stand", 1.0, over), _run("platform", "A", "stand", 1.0, over)


def test_strategy_a_all_current_matches_in_process(strategy_a):
    sim, plat = strategy_a
    assert plat["trips"] == [] and sim["trips"] == []
    assert set(np.unique(plat["modes"]).tolist()) == {int(AmplifierMode.CURRENT)}
    diff = _diff(plat["q"], sim["q"])
    # Standing, strategy A's integral action (K10) drives every joint's *reading* to the
    # reference, so constant perturbations (0.5 mA current rounding) leave no steady
    # error; what remains is the encoder: the homing offset (< 0.5 qc) shifts the true
    # position the integrator holds, and each reading rounds by 0.5 qc: <= 1.5 qc.
    for j in Joint:
        if default_description().joint(j).gear_ratio is None:
            continue
        assert diff[j.index] <= 1.5 * _qc_rad(j), (j, diff[j.index] / _qc_rad(j))


def test_supervisor_hold_switches_modes_through_the_platform():
    """A following-error trip on the platform: the supervisor's hold (K7: masters to
    POSITION at the measured angles, second motors DISABLED) crosses the wire as a mode
    switch in one cycle (P1) and the robot holds as it does in process.  The trip is
    provoked by a 30 qc velocity-cascade window while the left arm steps by 5 deg at 0.5 s
    (`step-19-5@0.5`; the seed's 2 s of standing first only add simulated time).  Same trip
    tick on both sides (the readings differ by < 1 qc, far less than the error's growth per
    tick during the step), and after it every encoder within the posture joints'
    quantisation bound of the mixed-mode test: the hold set-points are the readings in
    whole quadcounts, so each run holds where it was at the trip: apart by at most the
    mixed-mode bound (the torso joints' friction band included) + 1 qc."""
    over = {"control.supervisor.velocity_mode_window_qc": "30"}
    sim = _run("sim", "B", "step-19-5@0.5", 1.5, over)
    plat = _run("platform", "B", "step-19-5@0.5", 1.5, over)
    assert len(sim["trips"]) == len(plat["trips"]) == 1
    ts, tp = sim["trips"][0], plat["trips"][0]
    assert ts.reason == tp.reason and ts.reason.name == "FOLLOWING_ERROR"
    assert tp.action.name == "HOLD" and abs(ts.tick - tp.tick) <= 1
    after = slice(tp.tick + 2, None)
    held = plat["modes"][after]
    assert set(np.unique(held).tolist()) == {int(AmplifierMode.POSITION),
                                             int(AmplifierMode.DISABLED)}
    np.testing.assert_array_equal(held, sim["modes"][after])
    diff = _diff(plat["q"][after], sim["q"][after])
    bound, _ = _quantisation_bounds(sim["tree"]["control"])
    for j, b in bound.items():
        assert diff[j.index] <= b + _qc_rad(j), (j, np.degrees(diff[j.index]))
    assert np.nanmax(diff) > 0.0  # the two runs are separate (not one run compared twice)
