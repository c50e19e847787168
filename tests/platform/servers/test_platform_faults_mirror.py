"""Faults (a device unplugged mid-run, wrong device paths) and the TCP mirror."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from aaubot.errors import AaubotError
from aaubot.platform.robotio import PlatformConfig
from aaubot.platform.servers.mirror import MirrorClient, MirrorServer
from aaubot.platform.servers.serial_servers import main_fts, main_imu
from aaubot.platform.shm.layout import DeviceKind, Segment, ServerRole
from aaubot.platform.standin import EmulatedPlatform


def _wait(predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return False


@pytest.mark.parametrize("kind,index,words", [
    (DeviceKind.FTS, 0, "FTS amplifier SW ID 1"),  # Table 4.1 first row
    (DeviceKind.EPOS, 16, "0x13"),  # motor index 16 = joint 19, node 0x13 (Table K.1)
])
def test_unplugged_device_gives_watchdog_report_and_safe_state(kind, index, words):
    plat = EmulatedPlatform.start(PlatformConfig(lockstep=False))
    try:
        seg = plat.segment
        assert _wait(lambda: int(seg.read("cycle")["cycle"]) > 20, 20.0)
        emu = plat.emulation()  # the stand-in's view: the platform cannot see power stages
        assert emu["drive_enabled"].all()  # running: every amplifier enabled
        plat.unplug(kind, index)
        # the serial driver notices the closed pty at once, the EPOS watchdog after 5
        # cycles without TxPDO; a loaded machine runs ~50 cycles/s: 10 s is generous
        assert _wait(lambda: bool(seg.read("cycle")["safe_state"]), 10.0)
        message = bytes(seg.read("servers", ServerRole.CAN)["message"]).decode()
        assert words in message, message
        status = plat.status()
        health = {d["device"]: d["health"] for group in status["devices"].values()
                  for d in group}
        bad = [name for name, h in health.items() if h in ("failed", "disconnected")]
        assert any(words in name for name in bad), bad
        # safe state = every amplifier still on a bus disabled
        def all_off() -> bool:
            view = plat.emulation()
            return not (view["drive_enabled"] & view["node_present"]).any()

        assert _wait(all_off, 5.0)
    finally:
        report = plat.close()
    assert report["amplifiers_enabled_at_exit"] == []


def test_wrong_device_paths_stop_startup(capsys):
    name = f"wrongpath-{os.getpid()}"
    seg = Segment.create(name, replace=True)
    try:
        assert main_fts([f"--shm={name}", "--fts=/dev/ttyAAUBOT-missing"]) == 2
        err = capsys.readouterr().err
        assert "/dev/ttyAAUBOT-missing" in err and "cannot open" in err
        assert main_imu([f"--shm={name}", "--imu=/dev/ttyAAUBOT-imu-missing"]) == 2
        assert "/dev/ttyAAUBOT-imu-missing" in capsys.readouterr().err
        from aaubot.platform.servers.can_server import main as can_main

        assert can_main([f"--shm={name}", "--bus=1=nosuchinterface:x"]) == 2
        assert "nosuchinterface:x" in capsys.readouterr().err
        rec = seg.read("servers", ServerRole.RS485)
        assert b"/dev/ttyAAUBOT-missing" in bytes(rec["message"])
    finally:
        seg.close()


def test_mirror_serves_consistent_read_only_copy():
    name = f"mirror-{os.getpid()}"
    seg = Segment.create(name, replace=True)
    ro = Segment.attach(name, readonly=True)
    with pytest.raises(AaubotError, match="read-only"):
        MirrorServer(seg)
    server = MirrorServer(ro, rate_hz=200.0)
    assert server.address[0] == "127.0.0.1"  # default: this computer only
    server.start_thread()
    try:
        flags = seg.read("flags")
        flags["enable"][:7] = 1
        seg.write("flags", flags)
        cycle = seg.read("cycle")
        epos = seg.read("epos")
        client = MirrorClient(*server.address)
        assert client.layout["segment_size"] == len(seg.buffer)
        for k in range(1, 6):
            cycle["cycle"] = k
            cycle["time_s"] = 0.004 * (k - 1)
            epos["motor"]["position_rad"] = 0.01 * k
            epos["motor"]["sequence"] = k
            seg.write("epos", epos)
            seg.write("cycle", cycle)
            # frames are pushed at 200 Hz; read until one shows this write
            for _ in range(200):
                image = client.receive()
                if int(image.read("cycle")["cycle"]) == k:
                    break
            snap = image.snapshot()
            assert snap.sequence == k
            np.testing.assert_allclose(snap.joint_position_rad[1], 0.01 * k)  # joint 2
            assert image.read("epos")["cycle"] == 0  # untouched field stays as written
        client.close()
    finally:
        server.stop()
        ro.close()
        seg.close()
