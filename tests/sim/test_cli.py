"""`aaubot sim ...` commands print what the issue asks for."""

import argparse
import json
import subprocess
import sys

import pytest

from aaubot.errors import ConfigError
from aaubot.sim import commands
from aaubot.sim.client import SimClient


def main(argv):
    """Run `aaubot sim ...` through this area's own `register` only, so these tests do not
    depend on the other areas' commands (the real entry point is tested by
    test_serve_command_listens_on_loopback)."""
    parser = argparse.ArgumentParser(prog="aaubot")
    top = parser.add_subparsers(dest="command", required=True)
    sim = top.add_parser("sim").add_subparsers(dest="subcommand", required=True)
    commands.register({"": top, "sim": sim})
    args = parser.parse_args(argv)
    return args.func(args)


def _json(capsys, argv):
    code = main(argv)
    return code, json.loads(capsys.readouterr().out)


def test_verify_kinematics_json_prints_max_error_m(capsys):
    code, doc = _json(capsys, ["sim", "verify-kinematics", "--json"])
    assert code == 0
    assert 0 <= doc["max_error_m"] <= 1e-3  # issue 4: <= 1 mm
    assert {p["support"] for p in doc["phases"]} == {"right", "left"}


def test_stand_json_prints_the_issue_fields(capsys):
    code, doc = _json(capsys, ["sim", "stand", "--seconds", "1", "--json"])
    assert code == 0
    for key in ("fell", "max_base_tilt_deg", "min_base_height_m", "real_time_factor"):
        assert key in doc
    assert doc["fell"] is False and doc["seconds"] == pytest.approx(1.0)


def test_arm_step_and_inverse_dynamics_json(capsys):
    code, doc = _json(capsys, ["sim", "arm-step", "--seconds", "1", "--json"])
    assert code == 0 and doc["steady_state_error_counts"] <= 0.5 + 1e-9
    code, doc = _json(capsys, ["sim", "inverse-dynamics", "--samples", "5", "--json"])
    assert code == 0 and doc["max_rel_error"] < 1e-9


def test_bad_render_suffix_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="png or .mp4"):
        main(["sim", "render", "-o", str(tmp_path / "x.gif")])


def test_serve_command_listens_on_loopback():
    proc = subprocess.Popen([sys.executable, "-m", "aaubot.cli", "sim", "serve", "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        line = proc.stdout.readline()
        host_port = line.strip().rsplit(" ", 1)[-1]
        host, port = host_port.rsplit(":", 1)
        assert host == "127.0.0.1"
        with SimClient(host, int(port), timeout_s=30) as c:
            assert c.step_forward(2) == pytest.approx(0.008)
    finally:
        proc.terminate()
        proc.wait(timeout=10)
