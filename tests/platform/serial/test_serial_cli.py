"""`aaubot platform decode fts|imu` and `aaubot platform fts-throughput`."""

from __future__ import annotations

import json

import pytest

from aaubot.cli import main
from aaubot.platform.serial.lorenz import LorenzCommand, Telegram, encode_sosm_frame
from aaubot.platform.serial.throughput import measure_fts_streams


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_decode_fts_command(tmp_path, capsys):
    data = Telegram(LorenzCommand.ACK, 0xFF, 6).encode() + b"".join(
        encode_sosm_frame(-7 * k, 3 * k, k) for k in range(12))
    path = tmp_path / "fts.bin"
    path.write_bytes(data)
    code, out, _ = run(capsys, "platform", "decode", "fts", "--input", str(path))
    lines = [json.loads(x) for x in out.splitlines()]
    assert code == 0
    assert [x["counter"] for x in lines if x["type"] == "sosm_frame"] == list(range(12))
    path.write_bytes(b"\x00\x01" * 40)
    code, out, err = run(capsys, "platform", "decode", "imu", "--input", str(path))
    assert code == 2 and "unusable IMU capture" in err
    assert json.loads(out.splitlines()[-1])["usable"] is False


@pytest.mark.throughput
def test_six_fts_streams_lose_no_frame():
    """seed 4.7: six amplifiers at 1250 S/s.  Every frame an emulator sent must arrive
    (ground truth from the emulators' counters) and no counter may jump.

    A throughput measurement of this machine as much as of the code: six reader threads in
    one interpreter against six writers in another.  On the project's 2-core machine it lost
    3-8 % of the frames in 5 of 8 back-to-back runs with nothing else running (2026-12-16:
    the readers starve, their buffers overgrow and are flushed), so `scripts/test.sh` leaves
    it out (marker ``throughput``); run it, or ``aaubot platform fts-throughput --json``, on
    the machine that has to meet it."""
    result = measure_fts_streams(6, 2.0)
    assert result["frames_received"] == result["frames_sent"] > 6 * 2000
    assert result["lost_frames_counter_gaps"] == 0
    assert result["lost_frames_unaccounted"] == 0
    assert result["sync_losses"] == 0 and result["buffer_flushes"] == 0


def test_fts_read_and_imu_read_commands(capsys):
    from aaubot.platform.serial.lorenz_emulator import LorenzAmplifierEmulator
    from aaubot.platform.serial.xsens_emulator import XsensEmulator

    with LorenzAmplifierEmulator(6, 14693) as emu:
        code, out, _ = run(capsys, "platform", "fts-read", emu.port_path, "--sw-id", "6",
                           "--seconds", "0.3", "--every", "0.05")
    lines = [json.loads(x) for x in out.splitlines()]
    assert code == 0 and lines[0]["sw_id"] == 6
    assert lines[-1]["state"] == "stopped" and lines[-1]["samples"] > 100
    with XsensEmulator() as emu:
        code, out, _ = run(capsys, "platform", "imu-read", emu.port_path, "--seconds", "0.3")
    lines = [json.loads(x) for x in out.splitlines()]
    assert code == 0 and "quaternion_wxyz" in lines[0] and lines[-1]["lost_samples"] == 0
    code, _, err = run(capsys, "platform", "fts-read", "/dev/no-such-tty")
    assert code == 2 and "/dev/no-such-tty" in err
