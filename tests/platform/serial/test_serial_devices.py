"""Emulators and drivers talking over pseudo-terminals: start-up, streaming, faults."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import serial

from aaubot.errors import DeviceError
from aaubot.platform.calibration import ThreeBeamSensor
from aaubot.platform.serial.driver import DriverState
from aaubot.platform.serial.fts_layout import Foot, foot_amplifiers
from aaubot.platform.serial.lorenz import (
    HOST_ADDRESS,
    LorenzCommand,
    LorenzError,
    LorenzStreamParser,
    ReceivedTelegram,
    Telegram,
)
from aaubot.platform.serial.lorenz_driver import FtsAmplifierDriver, FtsFootReader
from aaubot.platform.serial.lorenz_emulator import LorenzAmplifierEmulator
from aaubot.platform.serial.sources import (
    FootBridgeSignals,
    constant_bridge_source,
    counts_to_mv_per_v,
    synthetic_imu_source,
)
from aaubot.platform.serial.xsens import DataId, OutputSetting
from aaubot.platform.serial.xsens_driver import XsensDriver
from aaubot.platform.serial.xsens_emulator import XsensEmulator

NOISE = 2.0   # counts RMS of the emulated amplifiers


@pytest.fixture
def thread_errors():
    """Collect exceptions escaping any thread (a driver must never let one out)."""
    errors = []
    old = threading.excepthook
    threading.excepthook = lambda args: errors.append(args.exc_value)
    yield errors
    threading.excepthook = old


def wait_for(predicate, timeout_s=3.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


def test_fts_driver_streams_from_emulator(thread_errors):
    shear, bending = 5000.0, -12000.0   # counts
    source = constant_bridge_source(counts_to_mv_per_v(shear), counts_to_mv_per_v(bending))
    with LorenzAmplifierEmulator(5, 14691, source, noise_counts_rms=NOISE, seed=1) as emu:
        driver = FtsAmplifierDriver(emu.port_path, expected_sw_id=5)
        driver.start()
        assert driver.sw_id == 5 and driver.spec.foot is Foot.RIGHT and driver.spec.beam == 2
        assert emu.streaming
        driver.start_thread()
        assert wait_for(lambda: driver.samples >= 500)
        status = driver.status()
        reading = driver.latest()
        driver.stop()
        assert wait_for(lambda: not emu.streaming), "stop sequence did not end SOSM"
    assert status.state is DriverState.STREAMING
    assert status.lost_samples == 0 and status.sync_losses == 0 and status.bad_bytes == 0
    # 6 sigma of Gaussian noise plus half a count of rounding
    assert abs(reading.shear_counts - shear) <= 6 * NOISE + 0.5
    assert abs(reading.bending_counts - bending) <= 6 * NOISE + 0.5
    assert thread_errors == []


def test_fts_driver_counts_every_frame_the_emulator_sent():
    with LorenzAmplifierEmulator(4, 14690, noise_counts_rms=NOISE) as emu:
        driver = FtsAmplifierDriver(emu.port_path)
        driver.start()
        driver.start_thread()
        time.sleep(0.5)
        emu.freeze()
        sent = emu.stats.frames_sent
        assert wait_for(lambda: driver.samples == sent, 1.0), (driver.samples, sent)
        driver.stop()


def test_newest_whole_frame_is_kept():
    from aaubot.platform.serial.lorenz import encode_sosm_frame

    driver = FtsAmplifierDriver("/dev/null-unused")
    driver._counting = True
    stream = b"".join(encode_sosm_frame(10 * c, -c, c) for c in range(20))
    driver._consume(stream + encode_sosm_frame(999, 999, 20)[:3], time.monotonic())
    latest = driver.latest()
    assert (latest.counter, latest.shear_counts, latest.bending_counts) == (19, 190, -19)


def test_wrong_port_path_is_a_clear_error():
    driver = FtsAmplifierDriver("/dev/does-not-exist-ttyUSB9")
    with pytest.raises(DeviceError, match="does-not-exist-ttyUSB9"):
        driver.start()
    assert driver.state is DriverState.CLOSED
    with pytest.raises(DeviceError, match="Xsens IMU port"):
        XsensDriver("/dev/does-not-exist-ttyUSB9").start()


def test_wrong_sw_id_is_refused():
    with LorenzAmplifierEmulator(6, 14693) as emu:
        driver = FtsAmplifierDriver(emu.port_path, expected_sw_id=4)
        with pytest.raises(DeviceError, match="SW ID 6, expected 4"):
            driver.start()
        assert driver.state is DriverState.CLOSED


def test_silent_device_fails_start_up():
    with LorenzAmplifierEmulator(1, 14729) as emu:
        emu.freeze()
        driver = FtsAmplifierDriver(emu.port_path, reply_timeout_s=0.2)
        with pytest.raises(DeviceError, match="no answer to restart"):
            driver.start()


def test_emulator_nacks_a_bad_sosm_request():
    with LorenzAmplifierEmulator(3, 14692) as emu:
        port = serial.Serial(emu.port_path, 115200, timeout=0.5)
        try:
            port.write(Telegram(LorenzCommand.GOTO_SPECIAL_MODE, 3, HOST_ADDRESS,
                                bytes([3, 7, 0, 0, ord("C")])).encode())
            parser = LorenzStreamParser()
            replies = []
            end = time.monotonic() + 1.0
            while not replies and time.monotonic() < end:
                replies = [e.telegram for e in parser.feed(port.read(64))
                           if isinstance(e, ReceivedTelegram)]
        finally:
            port.close()
    assert replies[0].command == LorenzCommand.NACK
    assert replies[0].parameters == bytes([LorenzError.BAD_PARAMETER])
    assert replies[0].address_from == 3


def test_unplugged_amplifier_ends_in_disconnected_without_traceback(thread_errors):
    emu = LorenzAmplifierEmulator(7, 14730).start()
    driver = FtsAmplifierDriver(emu.port_path, expected_sw_id=7)
    driver.start()
    thread = driver.start_thread()
    assert wait_for(lambda: driver.samples > 50)
    emu.close()                               # pull the USB plug
    assert wait_for(lambda: not thread.is_alive())
    status = driver.status()
    assert status.state is DriverState.DISCONNECTED
    assert "disconnected" in status.last_error and emu.port_path in status.last_error
    driver.stop()                             # safe after a disconnect
    assert driver.state is DriverState.DISCONNECTED
    assert thread_errors == []


def test_frozen_amplifier_trips_watchdog_then_fails(thread_errors):
    with LorenzAmplifierEmulator(1, 14729) as emu:
        driver = FtsAmplifierDriver(emu.port_path, watchdog_timeout_s=0.03, give_up_after_s=0.3)
        driver.start()
        thread = driver.start_thread()
        assert wait_for(lambda: driver.samples > 20)
        emu.freeze()
        assert wait_for(lambda: driver.state is DriverState.SILENT, 1.0)
        assert driver.status().watchdog_trips == 1
        assert wait_for(lambda: not thread.is_alive(), 2.0)
        assert driver.state is DriverState.FAILED
        assert "no data" in driver.status().last_error
    assert thread_errors == []


def test_foot_reader_recovers_the_wrench():
    wrench = np.array([40.0, -25.0, -330.0, 6.0, -9.0, 1.5])
    calibration = ThreeBeamSensor(seed=3).calibration()
    signals = FootBridgeSignals(lambda t: wrench, calibration)
    specs = foot_amplifiers(Foot.LEFT)
    emus = [LorenzAmplifierEmulator(s.sw_id, s.hw_id, signals.for_beam(s.beam),
                                    noise_counts_rms=NOISE, seed=s.beam).start() for s in specs]
    drivers = []
    try:
        for s, e in zip(specs, emus, strict=True):
            d = FtsAmplifierDriver(e.port_path, expected_sw_id=s.sw_id)
            d.start()
            d.start_thread()
            drivers.append(d)
        reader = FtsFootReader(Foot.LEFT, drivers, calibration)
        assert wait_for(lambda: reader.wrench() is not None)
        measured = reader.wrench().as_array()
    finally:
        for d in drivers:
            d.stop()
        for e in emus:
            e.close()
    # per-axis standard deviation of C (noise + rounding): sqrt(sum_j C_ij^2 (s^2 + 1/12));
    # the counts path also rounds the mV/V conversion (exact to 1e-12); allow 6 sigma
    sigma = np.sqrt((calibration.matrix ** 2).sum(axis=1) * (NOISE ** 2 + 1 / 12))
    assert np.all(np.abs(measured - wrench) <= 6 * sigma), (measured - wrench, sigma)
    with pytest.raises(DeviceError, match="belongs to the left foot, not the right"):
        FtsFootReader(Foot.RIGHT, drivers, calibration)


def test_xsens_driver_configures_and_streams(thread_errors):
    source = synthetic_imu_source(4)
    with XsensEmulator(source) as emu:
        driver = XsensDriver(emu.port_path)
        driver.start()
        assert emu.measuring and emu.packet_rate_hz == 200
        driver.start_thread()
        assert wait_for(lambda: driver.samples >= 60)
        reading = driver.latest()
        status = driver.status()
        driver.stop()
        assert wait_for(lambda: not emu.measuring), "GoToConfig on stop not honoured"
    assert status.lost_samples == 0 and status.state is DriverState.STREAMING
    data = reading.data
    expected = source(data.packet_counter / 200.0)   # packet n is sampled at n / 200 s
    # float32 on the wire: relative 6e-8, absolute 1e-6 covers values near zero
    np.testing.assert_allclose(data.quaternion_wxyz, expected.orientation_wxyz, atol=1e-6)
    np.testing.assert_allclose(data.rate_of_turn_rad_s, expected.rate_of_turn_rad_s, atol=1e-6)
    np.testing.assert_allclose(data.acceleration_m_s2, expected.acceleration_m_s2, atol=1e-5)
    assert thread_errors == []


def test_xsens_item_rates_are_honoured():
    output = (OutputSetting(DataId.PACKET_COUNTER, 0xFFFF),
              OutputSetting(DataId.QUATERNION, 200), OutputSetting(DataId.ACCELERATION, 100))
    with XsensEmulator() as emu:
        driver = XsensDriver(emu.port_path, output=output)
        driver.start()
        seen = []
        end = time.monotonic() + 1.0
        while len(seen) < 20 and time.monotonic() < end:
            if driver.poll():
                seen.append(driver.latest().data)
        driver.stop()
    with_acc = [d.packet_counter for d in seen if d.acceleration_m_s2 is not None]
    assert all(d.quaternion_wxyz is not None for d in seen)
    assert with_acc and all(c % 2 == 0 for c in with_acc)   # 100 Hz = every 2nd of 200 Hz


def test_xsens_refused_configuration_is_a_clear_error():
    with XsensEmulator() as emu:
        driver = XsensDriver(emu.port_path, output=(OutputSetting(DataId.QUATERNION, 7),))
        with pytest.raises(DeviceError, match="refused SetOutputConfiguration.*INVALID_PARAMETER"):
            driver.start()


def test_xsens_unplugged_and_silent(thread_errors):
    emu = XsensEmulator().start()
    driver = XsensDriver(emu.port_path, watchdog_timeout_s=0.05, give_up_after_s=2.0)
    driver.start()
    thread = driver.start_thread()
    assert wait_for(lambda: driver.samples > 10)
    emu.freeze()
    assert wait_for(lambda: driver.state is DriverState.SILENT, 1.0)
    emu.close()
    assert wait_for(lambda: not thread.is_alive())
    assert driver.state is DriverState.DISCONNECTED
    driver.stop()
    assert thread_errors == []


def test_emulator_config_and_raw_commands():
    def exchange(port, parser, telegram):
        port.write(telegram.encode())
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            got = [e.telegram for e in parser.feed(port.read(64))
                   if isinstance(e, ReceivedTelegram)]
            if got:
                return got[0]
        raise AssertionError("no reply")

    source = constant_bridge_source(counts_to_mv_per_v(-300.0), counts_to_mv_per_v(700.0))
    with LorenzAmplifierEmulator(4, 14690, source, noise_counts_rms=0.0) as emu:
        port = serial.Serial(emu.port_path, 115200, timeout=0.05)
        parser = LorenzStreamParser()
        try:
            hello = exchange(port, parser, Telegram(LorenzCommand.HELLO, 4, HOST_ADDRESS))
            assert hello.command == LorenzCommand.HELLO and hello.parameters == bytes([4])
            raw = exchange(port, parser, Telegram(LorenzCommand.READ_RAW, 4, HOST_ADDRESS))
            a, b = (int.from_bytes(raw.parameters[k:k + 2], "big", signed=True) for k in (0, 2))
            assert (a, b) == (-300, 700) and len(raw.parameters) == 9
            block0 = exchange(port, parser, Telegram(LorenzCommand.READ_CONFIG, 4, HOST_ADDRESS,
                                                     bytes([0])))
            assert block0.parameters[:4] == bytes([0]) + (14690).to_bytes(2, "big") + bytes([4])
            data = bytes(range(32))
            ack = exchange(port, parser, Telegram(LorenzCommand.WRITE_CONFIG, 4, HOST_ADDRESS,
                                                  bytes([9]) + data))
            assert ack.command == LorenzCommand.ACK
            back = exchange(port, parser, Telegram(LorenzCommand.READ_CONFIG, 4, HOST_ADDRESS,
                                                   bytes([9])))
            assert back.parameters == bytes([9]) + data
            short = exchange(port, parser, Telegram(LorenzCommand.WRITE_CONFIG, 4, HOST_ADDRESS,
                                                    bytes([9, 1])))
            assert short.command == LorenzCommand.NACK
            assert short.parameters == bytes([LorenzError.BAD_PARAMETER_SIZE])
            # a telegram for another address is ignored, an unknown command is refused
            port.write(Telegram(LorenzCommand.HELLO, 5, HOST_ADDRESS).encode())
            unknown = exchange(port, parser, Telegram(0x4B, 4, HOST_ADDRESS))
            assert unknown.command == LorenzCommand.NACK
            assert unknown.parameters == bytes([LorenzError.BAD_COMMAND])
        finally:
            port.close()
