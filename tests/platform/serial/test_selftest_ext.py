"""The serial devices' part of `aaubot platform selftest --emulate`."""

from aaubot.platform.serial.selftest_ext import serial_selftest


def test_serial_selftest_counts_six_fts_streams_and_the_imu():
    rep = serial_selftest(0.5, 250.0)
    assert rep["fts_amplifiers"] == 6
    assert rep["fts_frames_received"] > 0 and rep["fts_frames_lost"] == 0  # counted, not timed
    assert rep["imu"] is True and rep["imu_samples"] > 0 and rep["imu_lost_samples"] == 0
