"""Xsens MTi driver: configure MTData2 output and read it (seed 3.8; PROTOCOLS.md).

Start-up: GoToConfig (repeated, as a measuring device may be mid-packet), then
SetOutputConfiguration (quaternion, rate of turn, acceleration at 200 Hz, packet counter
and sample time fine with every packet), then GoToMeasurement; each must be acknowledged
(mid + 1) or start-up fails with :class:`DeviceError`.  The seed never wrote this
driver (seed 4.4: "the sensor server for it has not been created").

Bandwidth: one packet of these five items is 66 bytes; at 200 Hz that is 13,200 B/s,
more than 115200 baud 8N1 carries (11,520 B/s).  The driver therefore opens the port at
460800 baud; the MTi must be set to it once beforehand (not done here; S5).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from aaubot.errors import DeviceError
from aaubot.platform.serial.driver import DriverState, SerialStreamDriver
from aaubot.platform.serial.xsens import (
    IMU_SAMPLE_RATE_HZ,
    MtData2,
    OutputSetting,
    ReceivedMessage,
    XbusIssue,
    XbusParser,
    XsensErrorCode,
    XsensMid,
    default_output_configuration,
    encode_message,
    encode_output_configuration,
)

__all__ = ["ImuReading", "XsensDriver"]


@dataclass(frozen=True)
class ImuReading:
    """The newest MTData2 packet and the host's monotonic receive time."""

    data: MtData2
    received_s: float


class XsensDriver(SerialStreamDriver):
    what = "Xsens IMU"
    baudrate = 460800

    def __init__(self, port: str, *, rate_hz: int = IMU_SAMPLE_RATE_HZ,
                 output: tuple[OutputSetting, ...] | None = None,
                 watchdog_timeout_s: float = 0.05, give_up_after_s: float = 5.0,
                 poll_period_s: float = 0.005, reply_timeout_s: float = 0.5):
        super().__init__(port, watchdog_timeout_s=watchdog_timeout_s,
                         give_up_after_s=give_up_after_s, poll_period_s=poll_period_s,
                         reply_timeout_s=reply_timeout_s)
        self.output = output or default_output_configuration(rate_hz)
        self._parser = XbusParser(max_data_bytes=512)
        self._replies: list[ReceivedMessage] = []
        self._latest: ImuReading | None = None
        self._latest_lock = threading.Lock()
        self._last_counter: int | None = None
        self.bad_messages = 0

    def _exchange(self, mid: XsensMid, data: bytes, what: str, attempts: int = 1) -> bytes:
        want = mid + 1
        for _ in range(attempts):
            self._replies.clear()
            self._write(encode_message(mid, data))
            deadline = time.monotonic() + self.reply_timeout_s / attempts
            while time.monotonic() < deadline:
                self._consume(self._read_some(deadline), time.monotonic())
                for reply in self._replies:
                    if reply.message.mid == want:
                        return reply.message.data
                    if reply.message.mid == XsensMid.ERROR:
                        code = reply.message.data[0] if reply.message.data else None
                        try:
                            name = XsensErrorCode(code).name
                        except (ValueError, TypeError):
                            name = f"code {code}"
                        raise DeviceError(f"Xsens IMU on {self.port} refused {what}: "
                                          f"ERROR ({name})")
                self._replies.clear()
        raise DeviceError(f"Xsens IMU on {self.port}: no acknowledge of {what} within "
                          f"{self.reply_timeout_s:g} s (is it powered and connected?)")

    def _handshake(self) -> None:
        self._exchange(XsensMid.GOTO_CONFIG, b"", "GoToConfig", attempts=3)
        config = encode_output_configuration(self.output)
        echo = self._exchange(XsensMid.SET_OUTPUT_CONFIGURATION, config,
                              "SetOutputConfiguration")
        if echo and echo != config:
            raise DeviceError(f"Xsens IMU on {self.port} accepted a different output "
                              f"configuration ({echo.hex()} instead of {config.hex()})")
        self._last_counter = None
        self._exchange(XsensMid.GOTO_MEASUREMENT, b"", "GoToMeasurement")

    def _send_stop(self) -> None:
        if self._serial is not None:
            self._write(encode_message(XsensMid.GOTO_CONFIG))

    def _consume(self, data: bytes, now: float) -> int:
        new = 0
        newest: MtData2 | None = None
        for event in self._parser.feed(data):
            if isinstance(event, XbusIssue):
                self.bad_messages += 1
                continue
            if event.mtdata2 is not None:
                if self._state is DriverState.STARTING:
                    continue
                sample = event.mtdata2
                if sample.packet_counter is not None:
                    if self._last_counter is not None:
                        self.lost_samples += (sample.packet_counter - self._last_counter - 1) \
                            & 0xFFFF
                    self._last_counter = sample.packet_counter
                newest = sample
                new += 1
            else:
                self._replies.append(event)
        if newest is not None:
            with self._latest_lock:
                self._latest = ImuReading(newest, now)
        return new

    def _bad_bytes(self) -> int:
        return self._parser.garbage_bytes_total

    def latest(self) -> ImuReading | None:
        with self._latest_lock:
            return self._latest
