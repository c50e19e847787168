"""Trajectory CSV (header of issue 5) round trip, presets and parameter errors, CLI."""

import json

import numpy as np
import pytest

from aaubot.cli import main
from aaubot.dynamics.phases import SupportPhase
from aaubot.errors import ConfigError
from aaubot.gait.params import load_preset, preset_names
from aaubot.gait.trajectory import HEADER, Trajectory, load_csv


def test_csv_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    n = 7
    phases = tuple([SupportPhase.DSP_L] * 3 + [SupportPhase.SSP_R] * 4)
    tr = Trajectory(np.arange(n) * 0.004, phases,
                    rng.normal(size=(n, 19)), rng.normal(size=(n, 2)), rng.normal(size=(n, 2)),
                    {"note": "x"})
    path = tr.to_csv(tmp_path / "t.csv")
    first = path.read_text().splitlines()[0]
    assert first == ("time_s,phase," + ",".join(f"q{i}_rad" for i in range(1, 20))
                     + ",gcom_x_m,gcom_y_m,zmp_x_m,zmp_y_m")
    assert path.read_text().splitlines()[1].split(",")[1] == "DSP-L"
    back = load_csv(path)
    assert back.phases == tr.phases
    assert np.allclose(back.q_rad, tr.q_rad, atol=1e-9)  # 9 decimals written
    assert np.allclose(back.gcom_m, tr.gcom_m, atol=1e-6)  # 6 decimals written
    assert back.meta["note"] == "x"
    (tmp_path / "bad.csv").write_text("t,phase\n0,DSP-L\n")
    with pytest.raises(ConfigError, match="header"):
        load_csv(tmp_path / "bad.csv")
    assert HEADER[0] == "time_s"


def test_presets_load_and_errors_name_the_parameter():
    assert {"static", "static-fast", "seed-static", "seed-dynamic", "dynamic"} <= set(
        preset_names())
    with pytest.raises(ConfigError, match=r"torso_y_m = 2 is outside \[0, 0.4\] m"):
        load_preset("static", {"torso_y_m": "2"})
    with pytest.raises(ConfigError, match="unknown gait parameter 'torso_q'"):
        load_preset("static", {"torso_q": 1})
    with pytest.raises(ConfigError, match="unknown gait preset 'nope'"):
        load_preset("nope")
    with pytest.raises(ConfigError, match="max_time_fraction"):
        load_preset("static", {"max_time_fraction": 0.3})  # t3 before t2 (eq. 6.8)
    p = load_preset("static-fast")
    assert p.cycle_time_s == 10.0 and p.foot_separation_m == load_preset("static").foot_separation_m


def test_cli_plan_writes_csv_plots_and_json(tmp_path, capsys):
    out = tmp_path / "walk.csv"
    rc = main(["gait", "plan", "--preset", "static-fast", "--steps", "1", "--set",
               "control_rate_hz=50", "-o", str(out), "--json"])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["feasible"] and doc["trajectory_file"] == str(out)
    tr = load_csv(out)
    assert tr.period_s == pytest.approx(0.02)
    assert len(doc["plots"]) == 7 and all((tmp_path / p.split("/")[-1]).is_file()
                                          for p in doc["plots"])
    # a second in-process parser would re-register every area's commands; use a process
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "aaubot.cli", "gait", "plan", "--preset",
                        "static", "--set", "pelvis_yaw_deg=40", "-o", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "pelvis_yaw_deg = 40 is outside [0, 19] deg" in r.stderr


def test_plan_gives_the_controller_a_trajectory_at_the_control_period():
    from aaubot.gait.plan import plan

    tr = plan("static-fast", steps=2)
    assert tr.period_s == pytest.approx(1 / 250)  # seed 3.1: 250 Hz
    names = [p.seed_name for p in tr.phases]
    assert names[0].startswith("DSP") and names[-1].startswith("DSP")  # start and end standing
    assert {"SSP-L", "SSP-R", "DSP-L", "DSP-R"} <= set(names)
    qd = tr.qd_rad_s()
    assert np.abs(qd[:5]).max() < 1e-9 and np.abs(qd[-5:]).max() < 1e-9  # at rest at both ends
    assert tr.meta["scores"]["feasible"]
