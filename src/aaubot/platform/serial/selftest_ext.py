"""The serial devices' part of ``aaubot platform selftest --emulate``.

Six emulated Lorenz amplifiers (3 per foot, Table 4.1) streaming SOSM at 1250 S/s on
pseudo-terminals to six drivers, and one emulated Xsens MTi at 200 Hz to its driver, for the
same seconds as the CAN test.  Both run in real time (ptys have no simulated clock), in
parallel with nothing else; the counts are the drivers' own (counter gaps for the FTS,
packet-counter gaps for the IMU) and are checked against what the emulators sent.
"""

from __future__ import annotations

import time

from aaubot.platform.serial.throughput import measure_fts_streams


def measure_imu_stream(duration_s: float) -> dict:
    """One emulated MTi to its driver for ``duration_s``: samples, lost, rate."""
    from aaubot.platform.serial.xsens_driver import XsensDriver
    from aaubot.platform.serial.xsens_emulator import XsensEmulator

    emu = XsensEmulator().start()
    driver = XsensDriver(emu.port_path)
    try:
        driver.start()
        driver.start_thread()
        time.sleep(0.1)
        s0, t0 = driver.samples, time.monotonic()
        time.sleep(duration_s)
        st = driver.status()
        elapsed = time.monotonic() - t0
    finally:
        driver.stop()
        emu.close()
    return {"samples": st.samples, "lost_samples": st.lost_samples,
            "samples_per_s": round((st.samples - s0) / elapsed, 1),
            "state": st.state.value}


def serial_selftest(seconds: float, rate_hz: float) -> dict:
    """Extension for the CAN self-test report (``register_selftest_extension``)."""
    del rate_hz  # the serial devices stream at their own rates (1250 S/s, 200 Hz)
    duration = max(0.5, seconds)
    fts = measure_fts_streams(6, duration)
    imu = measure_imu_stream(duration)
    lost_fts = fts["lost_frames_counter_gaps"] + fts["lost_frames_unaccounted"]
    return {
        "fts_amplifiers": fts["amplifiers"],
        "fts_frames_received": fts["frames_received"],
        "fts_frames_lost": lost_fts,
        "fts_frames_per_s_per_amplifier": fts["frames_per_s_per_amplifier"],
        "imu": imu["state"] not in ("failed", "disconnected") and imu["samples"] > 0,
        "imu_samples": imu["samples"],
        "imu_lost_samples": imu["lost_samples"],
        "imu_samples_per_s": imu["samples_per_s"],
    }
