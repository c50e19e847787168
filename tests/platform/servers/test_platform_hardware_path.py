"""Issue 16 end to end: `platform emulate` (the stand-in robot, its own process) +
`platform probe` + `platform up` on its device file (the hardware path: no --emulate),
homing from the potentiometers against the stand-in's truth, the encoder-potentiometer
watch, `calibrate pots`, and a walk attached to the running platform."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from aaubot.platform.config import SEED_DEG_PER_STEP, load_config
from aaubot.robot.joints import ACTUATED

pytestmark = pytest.mark.slow
START_TIMEOUT_S = 90.0


def _first_pose_deg(gait: str) -> list[float]:
    """The first pose of ``gait``'s walk (deg, seed order): where ``aaubot walk --gait``
    starts, so the attached walk begins where the stand-in robot powers up."""
    from aaubot.walk.config import build_tree
    from aaubot.walk.runner import plan_reference

    ref, _ = plan_reference(build_tree({}), gait, 1)
    return [float(v) for v in np.degrees(ref.q_rad[0])]


# a standing pose that is not zero (the static-fast gait's first pose: since issue 11 the
# pelvis upright, knees 41.6 deg, waist pitch 9.6 deg)
POSE_DEG = _first_pose_deg("static-fast")
POSE = ",".join(f"{v:.9g}" for v in POSE_DEG)


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "aaubot.cli", *args]


class StandIn:
    """`aaubot platform emulate` in a subprocess; the devices and truth files."""

    def __init__(self, tmp: Path, *extra: str):
        self.devices = tmp / "devices.json"
        self.truth_path = tmp / "truth.json"
        self.out, self.err = tmp / "stand-in.out", tmp / "stand-in.err"
        with open(self.out, "w") as out, open(self.err, "w") as err:  # files: no pipe stalls
            self.proc = subprocess.Popen(
                _cli("platform", "emulate", "--devices-file", str(self.devices),
                     "--truth-file", str(self.truth_path), "--q0-deg", POSE, *extra),
                stdout=out, stderr=err, text=True)
        deadline = time.monotonic() + START_TIMEOUT_S
        while not self.devices.exists():
            assert self.proc.poll() is None, self.err.read_text()
            assert time.monotonic() < deadline, "stand-in did not come up"
            time.sleep(0.2)
        self.truth = json.loads(self.truth_path.read_text())

    def close(self) -> dict:
        self.proc.terminate()
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            raise AssertionError("the stand-in did not stop on SIGTERM: "
                                 + self.err.read_text()[-2000:]) from None
        return json.loads(self.out.read_text().strip().splitlines()[-1])


def _up(devices: Path, *extra: str, seconds: float | None = None) -> subprocess.Popen:
    args = ["platform", "up", "--devices-file", str(devices), "--read-window", "1", "--json"]
    if seconds is not None:
        args += ["--seconds", f"{seconds:g}"]
    return subprocess.Popen(_cli(*args, *extra), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _first_line(proc: subprocess.Popen) -> dict:
    line = proc.stdout.readline()
    assert line, proc.stderr.read()
    return json.loads(line)


def _stop(proc: subprocess.Popen) -> dict:
    if proc.poll() is None:
        proc.terminate()
    out, err = proc.communicate(timeout=60)
    lines = [ln for ln in out.splitlines() if ln.strip()]
    assert lines, err
    return json.loads(lines[-1])


def _expected_homing(truth: dict, config) -> np.ndarray:
    """What homing must find: the stand-in's code at its true pose (hidden calibration),
    read through the platform's configuration."""
    pots = truth["powerup"]["potentiometers"]
    out = np.full(19, np.nan)
    for j in ACTUATED:
        h = pots[str(int(j))]
        code = h["zero_code"] + math.degrees(truth["joint_rad"][j.index]) / h["deg_per_step"]
        out[j.index] = config.pot(j).angle_rad(code)
    return out


def test_probe_then_up_on_the_device_file_homes_and_the_drift_trips(tmp_path):
    """One stand-in (hidden offsets, gain errors, 1-step noise, joint 19 drifting 20 deg/s
    of model time): the probe finds Table K.1; `platform up` on the device file homes every
    joint to what its potentiometer says within 4 sigma of the mean (n readings) + the
    mV rounding; then the drift leaves the watch's band and trips layer 2."""
    stand_in = StandIn(tmp_path, "--seed", "3", "--pot-noise", "1", "--pot-drift", "19=20")
    try:
        probe = subprocess.run(_cli("platform", "probe", "--devices-file",
                                    str(stand_in.devices), "--json"),
                               capture_output=True, text=True, timeout=120)
        doc = json.loads(probe.stdout)
        assert len(doc["nodes_found"]) == 23
        assert doc["missing"] == doc["unexpected"] == doc["wrong_bus"] == []
        assert doc["identity_mismatch"] == []
        assert all(d["answered"] and d["in_table_4_1"] for d in doc["fts"])
        assert doc["fts_missing_sw_ids"] == [] and doc["imu"]["answered"]
        assert len(doc["potentiometers"]) == 17

        config = load_config()
        expected = _expected_homing(stand_in.truth, config)
        up = _up(stand_in.devices, seconds=60)
        first = _first_line(up)
        homing = first["homing"]
        assert homing["homed"] and homing["source"] == "potentiometers"
        assert homing["joint_rad"][0] is None and homing["joint_rad"][13] is None
        sigma = math.sqrt(1.0 + 1.0 / 12.0)  # noise + rounding, steps
        for j in ACTUATED:
            n = homing["samples"][j.index]
            tol = math.radians((4 * sigma / math.sqrt(n) + 0.05) * SEED_DEG_PER_STEP)
            assert abs(homing["joint_rad"][j.index] - expected[j.index]) < tol, j
        # the hidden offsets are there: the uncalibrated homing misses the truth
        err = np.abs(np.array([homing["joint_rad"][j.index] - stand_in.truth["joint_rad"]
                               [j.index] for j in ACTUATED]))
        assert np.degrees(err).max() > 1.0
        # drift 20 deg/s from t = 0 (homing at t = 0): the sliding mean of N = 25 cycles
        # leaves the band b at cycle b / (20 deg/s * 4 ms) + (N - 1) / 2
        band = config.watch.band_deg(SEED_DEG_PER_STEP, math.radians(POSE_DEG[18]))
        expect_cycle = band / (20.0 * 0.004) + (config.watch.window_cycles - 1) / 2
        deadline = time.monotonic() + 120
        status = {}
        while not status.get("safe_state"):
            assert time.monotonic() < deadline, "no trip"
            status = json.loads(up.stdout.readline())
        assert abs(status["cycle"] - expect_cycle) <= 5  # cycles run on before a report
        final = _stop(up)
        assert final["shutdown"] == "fault"
        assert "encoder-potentiometer watch: joint 19 (left_shoulder_pitch)" in \
            final["safe_state_reason"]
    finally:
        stopped = stand_in.close()
    assert stopped["amplifiers_enabled"] == 0


def _walk_commissioning(tmp_path: Path) -> Path:
    """The amplifier commissioning the walks' controllers are tuned for (their virtual
    robot's: 0x60F9 = 400 / 10000, P3), as `platform up --commissioning` takes it."""
    from aaubot.platform.can.commissioning import commissioning_from_amplifier
    from aaubot.walk.config import build_tree, sim_config

    sim, _ = sim_config(build_tree({}))
    path = tmp_path / "commissioning.json"
    path.write_text(commissioning_from_amplifier(sim.amplifier).to_json())
    return path


def test_calibrate_pots_recovers_the_hidden_offsets_and_homing_then_meets_the_truth(
        tmp_path):
    stand_in = StandIn(tmp_path, "--seed", "5", "--pot-noise", "0.5")
    out = tmp_path / "robot.toml"
    comm = _walk_commissioning(tmp_path)
    try:
        up = _up(stand_in.devices, "--lockstep", "--commissioning", str(comm))
        name = _first_line(up)["name"]
        cal = subprocess.run(_cli("calibrate", "pots", "--attach", name, "--known-deg", POSE,
                                  "--sweep-deg", "1.5", "--sweep-s", "0.6", "--out", str(out),
                                  "--json"), capture_output=True, text=True, timeout=300)
        assert cal.returncode == 0, cal.stderr
        result = json.loads(cal.stdout)
        _stop(up)
        hidden = stand_in.truth["powerup"]["potentiometers"]
        for jn, r in result["joints"].items():
            h = hidden[jn]
            # 4 standard errors of the fit, + the rounding bias of a 0.5-step-noise signal
            # (not fully dithered: < 0.1 step) and the encoder's 1 qc
            assert abs(r["zero_code"] - h["zero_code"]) < 4 * r["zero_code_se"] + 0.1, jn
            assert abs(r["deg_per_step"] - h["deg_per_step"]) < \
                4 * r["deg_per_step_se"] + 1e-4, jn
        offsets = [abs(h["zero_code"] - 512) for h in hidden.values()]
        assert max(offsets) > 20  # seed 5 hides offsets worth finding

        calibrated = load_config(out)
        up = _up(stand_in.devices, "--robot-config", str(out), seconds=1)
        homing = _first_line(up)["homing"]
        _stop(up)
        for j in ACTUATED:
            r = result["joints"][str(int(j))]
            n = homing["samples"][j.index]
            steps = 4 * r["zero_code_se"] + 0.1 + 4 * 0.6 / math.sqrt(n) + 0.05 + \
                4 * r["deg_per_step_se"] / SEED_DEG_PER_STEP * \
                abs(math.degrees(stand_in.truth["joint_rad"][j.index])) / SEED_DEG_PER_STEP
            tol = math.radians(steps * calibrated.pot(j).deg_per_step)
            assert abs(homing["joint_rad"][j.index] - stand_in.truth["joint_rad"][j.index]) \
                < tol, j
    finally:
        stand_in.close()


def test_a_walk_attached_to_the_platform_matches_the_emulate_walk(tmp_path):
    """`walk --backend platform --attach` on `platform up --lockstep` over the stand-in
    (the walk's virtual robot and amplifier commissioning; no hidden potentiometer
    errors) against `walk --backend platform --emulate`: same steps and figures."""
    from aaubot.platform.servers.simspec import SimSpec
    from aaubot.walk.config import build_tree, sim_config

    tree = build_tree({})
    sim, desc = sim_config(tree)
    spec = tmp_path / "sim.json"
    spec.write_text(SimSpec(sim, desc, float(tree["sim"]["floor_friction"])).to_json())
    comm = _walk_commissioning(tmp_path)
    walk = ["walk", "--gait", "static-fast", "--steps", "2", "--seconds", "0.4", "--json",
            "--no-video", "--quiet", "--backend", "platform"]
    stand_in = StandIn(tmp_path, "--seed", "0", "--pot-offset-rms", "0", "--pot-gain-rms",
                       "0", "--sim-spec", str(spec))
    try:
        up = _up(stand_in.devices, "--lockstep", "--commissioning", str(comm))
        first = _first_line(up)
        attached = subprocess.run(_cli(*walk, "--attach", first["name"]), capture_output=True,
                                  text=True, timeout=400, env={**os.environ})
        _stop(up)
    finally:
        stand_in.close()
    assert attached.returncode == 0, attached.stderr
    emulated = subprocess.run(_cli(*walk, "--emulate"), capture_output=True, text=True,
                              timeout=400)
    assert emulated.returncode == 0, emulated.stderr
    a, e = json.loads(attached.stdout), json.loads(emulated.stdout)
    assert a["steps_completed"] == e["steps_completed"] and a["fell"] == e["fell"] is False
    # The runs differ by the homing: `--emulate` takes its encoders as homed exactly, the
    # attached platform homed from the potentiometers (no hidden offsets here, 1-step
    # noise: the mean of >= 8 readings, ~0.04 deg RMS per joint).  The walk starts where the
    # stand-in stands, so a joint's homing error is a tracking error at the first tick
    # (the encoder reads truth + error, the plan starts at truth).  Hence the maximum may
    # differ by up to the largest homing error, plus 0.05 deg for the rest (the RMS over
    # the 0.4 s differs by < 0.02 deg).
    homing_error_deg = max(
        abs(math.degrees(first["homing"]["joint_rad"][j.index]
                         - stand_in.truth["joint_rad"][j.index])) for j in ACTUATED)
    assert abs(a["joint_tracking_rms_deg"] - e["joint_tracking_rms_deg"]) < 0.02
    # measured: attached max = the homing error to 1e-4 deg (0.057-0.066), emulated 0.026
    assert abs(a["joint_tracking_max_deg"] - e["joint_tracking_max_deg"]) < \
        homing_error_deg + 0.05, (homing_error_deg, a["joint_tracking_max_deg"],
                                  e["joint_tracking_max_deg"])


def test_a_walk_on_a_platform_whose_potentiometer_drifts_ends_with_the_watch_reason(tmp_path):
    """Layer 2 of issue 16 as a walk meets it: `walk --attach` on `platform up --lockstep`
    over a stand-in whose joint 19 potentiometer drifts 20 deg/s (model time).  The CAN
    server's watch trips (cycle ~43, see the drift test above), every amplifier goes off,
    and the walk's own supervisor reports it: the first trip of its summary has the reason
    `encoder-potentiometer disagreement`, naming joint 19; the walk ends normally (exit 0)
    with the steps counted before it."""
    from aaubot.platform.servers.simspec import SimSpec
    from aaubot.walk.config import build_tree, sim_config

    tree = build_tree({})
    sim, desc = sim_config(tree)
    spec = tmp_path / "sim.json"
    spec.write_text(SimSpec(sim, desc, float(tree["sim"]["floor_friction"])).to_json())
    comm = _walk_commissioning(tmp_path)
    stand_in = StandIn(tmp_path, "--seed", "0", "--pot-offset-rms", "0", "--pot-gain-rms",
                       "0", "--pot-drift", "19=20", "--sim-spec", str(spec))
    try:
        up = _up(stand_in.devices, "--lockstep", "--commissioning", str(comm))
        name = _first_line(up)["name"]
        walk = subprocess.run(_cli("walk", "--gait", "static-fast", "--steps", "2", "--seconds",
                                   "0.6", "--json", "--no-video", "--quiet", "--backend",
                                   "platform", "--attach", name),
                              capture_output=True, text=True, timeout=400)
        final = _stop(up)
    finally:
        stand_in.close()
    assert walk.returncode == 0, walk.stderr[-3000:]
    summary = json.loads(walk.stdout)
    trips = summary.get("supervisor_trips", summary.get("details", {}).get("supervisor_trips"))
    assert trips, summary
    assert trips[0]["reason"] == "encoder-potentiometer disagreement"
    assert trips[0]["action"] == "disable"
    assert "joint 19 (left_shoulder_pitch)" in trips[0]["detail"]
    # the drift leaves the band at cycle b / (20 deg/s * 4 ms) + 12 (the drift test): the
    # walk's first tick reads cycle 1, so its trip comes one tick after that cycle
    config = load_config()
    band = config.watch.band_deg(SEED_DEG_PER_STEP, math.radians(POSE_DEG[18]))
    expect = band / (20.0 * 0.004) + (config.watch.window_cycles - 1) / 2
    assert abs(trips[0]["tick"] - expect) <= 5
    assert "encoder-potentiometer watch: joint 19" in final["safe_state_reason"]
