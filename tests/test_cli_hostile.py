"""The command line as a hostile but ordinary user meets it (issue 13): every case of the
issue, then a seeded, bounded hypothesis fuzz over every subcommand's options."""

from __future__ import annotations

import argparse
import json
import os
import socket
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from aaubot import cli

NAN19 = "0,nan" + ",0" * 17


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    """``cli.main`` in process: (exit code, stdout, stderr); argparse's exits included."""
    try:
        code = cli.main(argv)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 2
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code: int, out: str, err: str) -> None:
    assert code == 2, (code, err)
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    assert out == ""  # with or without --json: nothing half-written


@pytest.fixture
def files(tmp_path):
    binary = tmp_path / "binary.csv"
    binary.write_bytes(bytes(range(256)) * 4)
    empty = tmp_path / "empty.csv"
    empty.write_bytes(b"")
    folder = tmp_path / "folder"
    folder.mkdir()
    return {"binary": binary, "empty": empty, "folder": folder, "tmp": tmp_path}


@pytest.mark.parametrize("argv", [
    ["model", "fk", "--deg", NAN19],  # before: exit 0 with NaN output
    ["model", "fk", "--deg", NAN19, "--json"],  # before: traceback, half-written JSON
    ["model", "fk", "--deg", "0,inf" + ",0" * 17],
    ["platform", "bus-budget", "--rate", "inf"],  # before: crash
    ["platform", "selftest", "--emulate", "--rate", "inf"],  # before: crash
    ["identify", "motor", "x.csv", "--substeps", "0"],  # before: "success", +-inf
    ["gait", "plan", "--steps", "-3", "-o", "p.csv"],
    ["walk", "--seconds", "-1"],
    ["bench", "ik", "--poses", "0"],
    ["model", "linearize", "--theta-deg", NAN19],
    ["sim", "serve", "--port", "70000"],
    ["platform", "up", "--emulate", "--seconds", "nan"],
    ["platform", "up", "--emulate", "--estop-at", "-1"],
    # before: "ZeroDivisionError: float division by zero"
    ["walk", "--steps", "1", "--no-video", "--set", "control.loop.period_s=0"],
    ["walk", "--steps", "1", "--no-video", "--set", "control.loop.period_s=nan"],
    ["walk", "--steps", "1", "--no-video", "--set", "sim.mass_scale=inf"],
])
def test_numbers_must_be_finite_and_in_range(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert_one_line_error(*run(argv, capsys))


def test_noise_nan_writes_no_csv(capsys, tmp_path):
    out = tmp_path / "rig.csv"
    assert_one_line_error(*run(["calibrate", "fts", "--generate-rig", str(out),
                                "--noise-counts", "nan"], capsys))
    assert not out.exists()  # before: a CSV of NaN with exit 0


def test_file_problems_are_one_line(capsys, files):
    b, f = str(files["binary"]), str(files["folder"])
    cases = [
        ["gait", "plan", "-o", f],  # before: IsADirectoryError traceback
        ["walk", "--out", b],  # before: traceback
        ["identify", "motor", b],  # before: UnicodeDecodeError traceback
        ["identify", "motor", f],
        ["identify", "motor", str(files["tmp"] / "missing.csv")],
        ["calibrate", "fts", b],
        ["calibrate", "fts", f],
        ["calibrate", "fts", str(files["empty"])],
        ["model", "plot", "-o", f],
    ]
    for argv in cases:
        code, out, err = run(argv, capsys)
        assert_one_line_error(code, out, err)


def test_read_only_target(capsys, files):
    """A folder the user cannot write: one line and exit 2.  As root, permission bits stop
    nothing, so the target is then a folder in sysfs, where not even root creates files."""
    ro = files["tmp"] / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if os.access(ro, os.W_OK):
            ro = Path("/sys")
            if not ro.is_dir() or _can_create_in(ro):
                pytest.skip("no folder here that stops this user's writes")
        assert_one_line_error(*run(["gait", "plan", "-o", str(ro / "p.csv")], capsys))
        assert_one_line_error(*run(["walk", "--out", str(ro / "w")], capsys))
    finally:
        (files["tmp"] / "ro").chmod(0o700)


def _can_create_in(folder: Path) -> bool:
    try:
        (folder / "aaubot-write-probe").mkdir()
    except OSError:
        return False
    (folder / "aaubot-write-probe").rmdir()
    return True


def test_sim_serve_on_a_busy_port(capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        code, out, err = run(["sim", "serve", "--port", str(s.getsockname()[1])], capsys)
    assert_one_line_error(code, out, err)
    assert "cannot listen" in err  # before: OSError traceback


def test_walk_out_refuses_earlier_results_unless_forced(tmp_path):
    """Before: `walk --out` on an earlier result folder overwrote it silently and an old
    walk.mp4 stayed beside the new summary."""
    from aaubot.cli_types import prepare_out_dir, record_results
    from aaubot.errors import ConfigError

    out = tmp_path / "run"
    before = prepare_out_dir(out)
    for name in ("summary.json", "walk.mp4"):
        (out / name).write_text("old")
    assert record_results(out, before) == ["summary.json", "walk.mp4"]
    (out / "aaubot1.urdf").write_text("not a result")  # e.g. scripts/main.sh's export
    with pytest.raises(ConfigError, match="earlier run"):
        prepare_out_dir(out)
    prepare_out_dir(out, force=True)
    assert sorted(p.name for p in out.iterdir()) == ["aaubot1.urdf"]  # old results gone


def test_walk_cli_refuses_the_folder_before_any_work(capsys, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    code, stdout, err = run(["walk", "--out", str(out), "--json"], capsys)
    assert_one_line_error(code, stdout, err)
    assert "--force" in err


def test_json_is_a_whole_document_or_nothing(capsys, monkeypatch):
    """A handler that fails after printing part of its JSON leaves stdout empty."""
    from aaubot.kinematics import commands as kc

    def half(args):
        print('{"joints": [')
        raise ValueError("mid-document failure")

    monkeypatch.setattr(kc, "_fk", half)
    code, out, err = run(["model", "fk", "--json"], capsys)
    assert_one_line_error(code, out, err)
    code, out, _ = run(["model", "info", "--json"], capsys)
    assert code == 0 and json.loads(out)["joints"]


def test_an_internal_error_is_one_line_exit_1(capsys, monkeypatch):
    from aaubot.robot import commands as rc

    def bug(args):
        raise RuntimeError("something no check foresaw")

    monkeypatch.setattr(rc, "_info", bug)
    code, out, err = run(["model", "info"], capsys)
    assert code == 1 and "Traceback" not in err and len(err.strip().splitlines()) == 1


# ---- the fuzz --------------------------------------------------------------------------

def _subcommands() -> list[tuple[list[str], argparse.ArgumentParser]]:
    parser = cli.build_parser()
    found = []

    def walk(p: argparse.ArgumentParser, path: list[str]) -> None:
        subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs:
            found.append((path, p))
            return
        for action in subs:
            for name, child in action.choices.items():
                walk(child, [*path, name])

    walk(parser, [])
    return found


SUBCOMMANDS = _subcommands()
HOSTILE = ["nan", "NaN", "inf", "-inf", "1e309", "-1e309", "1e300", "-1", "0", "-0", "",
           " ", "99999999999999999999999", "-99999999999999999999999", "1.5", "abc",
           "0x10", "1,2,nan", "\x00", "../../..", "/dev/null", "/nonexistent/dir/file"]
NUMERIC_NAMES = {"float", "int", "number", "integer", "finite_float", "positive_float",
                 "nonnegative_float", "positive_int", "nonnegative_int", "port_number",
                 "seed_int", "list of numbers", "_rate", "_steps"}


def _value_options(p: argparse.ArgumentParser) -> list[argparse.Action]:
    return [a for a in p._actions if a.option_strings and a.nargs != 0
            and not isinstance(a, argparse._HelpAction)]


def test_every_numeric_option_refuses_nan_and_inf(capsys):
    """Parser level, every subcommand: an option whose type is a number refuses NaN, inf
    and 1e309 (exit 2, one line).  Handlers are not run."""
    checked = 0
    for path, p in SUBCOMMANDS:
        for action in _value_options(p):
            name = getattr(action.type, "__name__", "")
            if name not in NUMERIC_NAMES:
                continue
            for bad in ("nan", "inf", "-inf", "1e309"):
                with pytest.raises(SystemExit) as info:
                    p.parse_args([action.option_strings[-1], bad]
                                 + (["1"] * (action.nargs - 1) if isinstance(action.nargs, int)
                                    else []))
                assert info.value.code == 2, (path, action.option_strings, bad)
                err = capsys.readouterr().err
                assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
            checked += 1
    assert checked >= 40  # every command module takes part (the count at this writing: 60+)


FAST_REAL = {("identify", "motor"), ("calibrate", "fts"), ("platform", "decode", "can"),
             ("platform", "decode", "fts"), ("platform", "decode", "imu"), ("model", "info"),
             ("gait", "presets"), ("platform", "bus-budget")}


@seed(13)
@settings(max_examples=120, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture,
                                 HealthCheck.too_slow])
@given(data=st.data())
def test_fuzz_every_subcommand(data, capsys, files, monkeypatch):
    """Hostile values for one to three options of a random subcommand (and its positional
    arguments): the exit code is 0, 1 or 2 and no traceback reaches the user.  Commands that
    would start long runs have their handler replaced after parsing (their validation is in
    the argparse types); the fast, file-reading ones run for real."""
    monkeypatch.chdir(files["tmp"])
    path, p = data.draw(st.sampled_from(SUBCOMMANDS), label="command")
    paths = [str(files["binary"]), str(files["empty"]), str(files["folder"]),
             str(files["tmp"] / "new.out")]
    values = st.sampled_from(HOSTILE + paths)
    argv = list(path)
    for action in p._actions:  # positional arguments
        if not action.option_strings and action.nargs != 0 and \
                not isinstance(action, argparse._SubParsersAction):
            argv.append(data.draw(values, label=action.dest))
    options = _value_options(p)
    if options:
        for action in data.draw(st.lists(st.sampled_from(options), min_size=1, max_size=3,
                                         unique_by=lambda a: a.dest), label="options"):
            n = action.nargs if isinstance(action.nargs, int) else 1
            argv += [action.option_strings[-1]] + [data.draw(values) for _ in range(n)]
    if tuple(path) not in FAST_REAL:
        parser = cli.build_parser()
        original = parser.parse_args

        def parse_only(argv_=None, namespace=None):  # the argparse types run here
            args = original(argv_, namespace)
            args.func = lambda _args: 0
            return args

        parser.parse_args = parse_only
        monkeypatch.setattr(cli, "build_parser", lambda: parser)
    monkeypatch.setattr("sys.stdin", _BinaryStdin(files["binary"]))
    code, out, err = run(argv, capsys)
    assert code in (0, 1, 2), (argv, code, err)
    assert "Traceback" not in err, (argv, err)


class _BinaryStdin:
    """stdin for `platform decode`: the binary file's bytes."""

    def __init__(self, path: Path):
        import io

        self.buffer = io.BytesIO(path.read_bytes())

    def read(self, *a):
        return self.buffer.read(*a).decode("latin-1")
