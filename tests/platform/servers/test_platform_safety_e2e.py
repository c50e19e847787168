"""`aaubot platform up --emulate --json` as a hostile user meets it (issue 13): the CAN
server killed, the platform terminated, the emergency stop.  Each runs the real process
tree and reads the final JSON report."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

START_TIMEOUT_S = 90.0  # start-up of the whole tree on a loaded 2-core host


def _children(pid: int) -> dict[int, str]:
    out = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            cmd = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if int(stat[1]) == pid:
            out[int(entry)] = cmd
    return out


class UpRun:
    """`platform up` in a subprocess with its own TMPDIR; JSON lines on stdout."""

    def __init__(self, tmp_path: Path, *args: str):
        self.tmp = tmp_path / "tmp"
        self.tmp.mkdir()
        env = dict(os.environ, TMPDIR=str(self.tmp))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "aaubot.cli", "platform", "up", "--emulate", "--json",
             *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        self.lines: list[dict] = []

    def wait_running(self) -> dict:
        """Read until the first status line with the CAN server cycling."""
        deadline = time.monotonic() + START_TIMEOUT_S
        for line in self.proc.stdout:
            doc = json.loads(line)  # every line is a whole JSON document
            self.lines.append(doc)
            if doc.get("servers", {}).get("can", {}).get("state") == "running":
                return doc
            assert time.monotonic() < deadline, "platform did not come up"
        raise AssertionError(f"platform exited early: {self.proc.wait()} "
                             f"{self.proc.stderr.read()[-2000:]}")

    def finish(self, timeout_s: float = 60.0) -> dict:
        out, err = self.proc.communicate(timeout=timeout_s)
        assert "Traceback" not in err, err[-3000:]
        self.lines += [json.loads(line) for line in out.splitlines()]
        return self.lines[-1]

    @property
    def shm(self) -> str:
        return self.lines[0]["shared_memory"]


def _assert_nothing_left(run: UpRun) -> None:
    assert not os.path.exists(run.shm), "shared-memory segment left behind"
    assert list(run.tmp.iterdir()) == [], "temporary files left behind"


def test_sigkill_of_the_can_server_leaves_no_amplifier_enabled(tmp_path):
    """Before: exit 1 and 'amplifiers enabled at exit: 23'.  Now the amplifiers' heartbeat
    consumers notice the silent master and switch themselves off."""
    run = UpRun(tmp_path, "--seconds", "60")
    run.wait_running()
    can = [pid for pid, cmd in _children(run.proc.pid).items()
           if "aaubot.platform.servers.can_server" in cmd]  # (not the test's tmp path)
    assert len(can) == 1
    os.kill(can[0], signal.SIGKILL)
    final = run.finish()
    assert run.proc.returncode == 1
    assert final["amplifiers_enabled_at_exit"] == []
    assert final["heartbeat_disabled"] == 23  # every amplifier noticed on its own
    assert final["shutdown"] == "fault"
    assert "CAN server exited (-9)" in final["safe_state_reason"]
    _assert_nothing_left(run)


def test_sighup_takes_the_sigterm_path():
    """SIGHUP and SIGTERM raise the same stop in `platform up`'s loop (SIGTERM end to end
    below; one start-up of the process tree costs tens of seconds on this host)."""
    from aaubot.platform.up import _install_stop_handlers, _restore_handlers, _Stop

    old = _install_stop_handlers()
    try:
        for sig in (signal.SIGHUP, signal.SIGTERM):
            with pytest.raises(_Stop) as info:
                os.kill(os.getpid(), sig)
                time.sleep(1.0)
            assert info.value.signum == sig and str(info.value) == sig.name
    finally:
        _restore_handlers(old)
    assert signal.getsignal(signal.SIGHUP) is old[signal.SIGHUP]


@pytest.mark.parametrize("sig", [signal.SIGTERM])
def test_sigterm_shuts_down_in_order(tmp_path, sig):
    """Before: SIGTERM gave rc 143, no report, and left the segment and five logs."""
    run = UpRun(tmp_path, "--seconds", "60")
    run.wait_running()
    run.proc.send_signal(sig)
    final = run.finish()
    assert run.proc.returncode == 0
    assert final["shutdown"] == "signal"
    assert final["amplifiers_enabled_at_exit"] == []
    assert final["safe_state_reason"] == f"orderly shutdown on {sig.name}"
    assert final["heartbeat_disabled"] == 0  # the CAN server disabled them itself
    _assert_nothing_left(run)


def test_estop_at_quick_stops_every_amplifier_within_one_cycle(tmp_path):
    run = UpRun(tmp_path, "--seconds", "3", "--estop-at", "1")
    final = run.finish(timeout_s=START_TIMEOUT_S + 30)
    assert run.proc.returncode == 1  # the emergency stop is a safe state
    assert final["shutdown"] == "fault"
    assert final["safe_state_reason"].startswith("emergency stop (supervisor: --estop-at 1 s")
    assert final["estop"]["amplifiers_quick_stopped"] == 23
    # 0: every amplifier was in quick stop before the SYNC after the one that saw it
    assert final["estop_latency_cycles"] == 0
    assert final["amplifiers_enabled_at_exit"] == []
    statuses = [doc for doc in run.lines if "cycle" in doc]
    assert statuses[-1]["safe_state"]  # latched until the end
    assert "EMERGENCY STOP" in statuses[-1]["servers"]["can"]["message"]
    _assert_nothing_left(run)
