"""FTS amplifier driver (seed 4.7.2 ``startFtsAmpl()`` / ``FtsAmplHandler()``).

Start-up: open the port (115200 8N1, no flow control), restart the amplifier, read the
hello telegram with its SW ID and check it against Table 4.1, switch to SOSM (1250 S/s,
channels A and B, endless) and require the acknowledge.  Then every poll parses the
stream; the newest whole frame is what :meth:`FtsAmplifierDriver.latest` returns
(seed: "only the newest whole message will be used").  :class:`FtsFootReader` combines
the three amplifiers of a foot into its wrench through the calibration (eq. 3.4).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from aaubot.errors import DeviceError
from aaubot.platform.calibration import FtsCalibration
from aaubot.platform.serial.driver import SerialStreamDriver
from aaubot.platform.serial.fts_layout import (
    AmplifierSpec,
    Foot,
    amplifier_by_sw_id,
    bridge_vector,
)
from aaubot.platform.serial.lorenz import (
    BROADCAST_ADDRESS,
    HOST_ADDRESS,
    STOP_SEQUENCE,
    LorenzCommand,
    LorenzError,
    LorenzStreamParser,
    ReceivedTelegram,
    SosmChannels,
    SosmFrame,
    SosmRate,
    StreamIssue,
    StreamIssueKind,
    Telegram,
    sosm_start_parameters,
)
from aaubot.robotio.interface import Wrench

__all__ = ["FtsReading", "FtsAmplifierDriver", "FtsFootReader"]


@dataclass(frozen=True)
class FtsReading:
    """The newest frame of one amplifier: shear bridge (channel A) and bending bridge
    (channel B) in counts, the sync counter, and the host's monotonic receive time."""

    sw_id: int
    counter: int
    shear_counts: int
    bending_counts: int
    received_s: float


class FtsAmplifierDriver(SerialStreamDriver):
    """One Lorenz amplifier on one USB/RS485 converter (seed 4.7.1)."""

    what = "FTS amplifier"
    baudrate = 115200
    STOP_PAUSE_S = 0.02
    """Quiet time after the stop sequence, so that the amplifier does not take the
    restart telegram's STX as a fourth 0x02."""

    def __init__(self, port: str, *, expected_sw_id: int | None = None,
                 rate: SosmRate = SosmRate.S_1250, watchdog_timeout_s: float = 0.05,
                 give_up_after_s: float = 5.0, poll_period_s: float = 0.002,
                 reply_timeout_s: float = 0.5, max_backlog_bytes: int = 4096):
        super().__init__(port, watchdog_timeout_s=watchdog_timeout_s,
                         give_up_after_s=give_up_after_s, poll_period_s=poll_period_s,
                         reply_timeout_s=reply_timeout_s)
        self.expected_sw_id = expected_sw_id
        self.rate = SosmRate(rate)
        self.sw_id: int | None = None
        self.spec: AmplifierSpec | None = None
        self._parser = LorenzStreamParser(max_backlog_bytes=max_backlog_bytes)
        self._latest: FtsReading | None = None
        self._latest_lock = threading.Lock()
        self._replies: list[Telegram] = []
        self._counting = False   # frames count once the SOSM start is acknowledged
        self._awaiting_sosm_ack = False

    # -- start-up -----------------------------------------------------------------------
    def _request(self, telegram: Telegram, want: set[int], what: str) -> Telegram:
        self._replies.clear()
        self._write(telegram.encode())
        return self._await(want, what)

    def _await(self, want: set[int], what: str) -> Telegram:
        deadline = time.monotonic() + self.reply_timeout_s
        while True:
            for reply in self._replies:
                if reply.command in want:
                    self._replies.remove(reply)
                    return reply
                if reply.command == LorenzCommand.NACK:
                    code = reply.parameters[0] if reply.parameters else None
                    try:
                        name = LorenzError(code).name if code is not None else "no code"
                    except ValueError:
                        name = f"code {code}"
                    raise DeviceError(f"FTS amplifier on {self.port} refused {what}: NACK "
                                      f"({name})")
            self._replies.clear()
            data = self._read_some(deadline)
            if not data and time.monotonic() >= deadline:
                raise DeviceError(f"FTS amplifier on {self.port}: no answer to {what} within "
                                  f"{self.reply_timeout_s:g} s (is it powered and connected?)")
            self.samples += self._consume(data, time.monotonic())

    def _handshake(self) -> None:
        # stop a stream left running by an earlier session, then restart (seed 4.7.2)
        self._write(STOP_SEQUENCE)
        time.sleep(self.STOP_PAUSE_S)
        self._serial.reset_input_buffer()
        hello = self._request(Telegram(LorenzCommand.RESTART, BROADCAST_ADDRESS, HOST_ADDRESS),
                              {LorenzCommand.HELLO}, "restart (waiting for its hello)")
        if len(hello.parameters) < 1:
            raise DeviceError(f"FTS amplifier on {self.port}: hello without SW ID")
        sw_id = hello.parameters[0]
        if self.expected_sw_id is not None and sw_id != self.expected_sw_id:
            raise DeviceError(f"FTS amplifier on {self.port} reports SW ID {sw_id}, expected "
                              f"{self.expected_sw_id} (Table 4.1): wrong converter plugged?")
        self.sw_id = sw_id
        try:
            self.spec = amplifier_by_sw_id(sw_id)
        except KeyError:
            self.spec = None
        start = Telegram(LorenzCommand.GOTO_SPECIAL_MODE, sw_id, HOST_ADDRESS,
                         sosm_start_parameters(self.rate, 0, SosmChannels.BOTH))
        self._parser.reset_sync()
        self._awaiting_sosm_ack = True
        try:
            self._request(start, {LorenzCommand.ACK}, f"SOSM start at {int(self.rate)} S/s")
        finally:
            self._awaiting_sosm_ack = False

    def _send_stop(self) -> None:
        if self._serial is not None:
            self._write(STOP_SEQUENCE)

    # -- streaming ----------------------------------------------------------------------
    def _consume(self, data: bytes, now: float) -> int:
        new = 0
        newest: SosmFrame | None = None
        for event in self._parser.feed(data):
            if isinstance(event, SosmFrame):
                if self._counting:
                    newest = event
                    new += 1
            elif isinstance(event, ReceivedTelegram):
                self._replies.append(event.telegram)
                if self._awaiting_sosm_ack and event.telegram.command == LorenzCommand.ACK:
                    self._counting = True
            elif isinstance(event, StreamIssue):
                if event.kind is StreamIssueKind.COUNTER_GAP:
                    self.lost_samples += event.length
                elif event.kind is StreamIssueKind.SYNC_LOST:
                    self.sync_losses += 1
                elif event.kind is StreamIssueKind.BUFFER_FLUSHED:
                    self.buffer_flushes += 1
        if newest is not None:
            reading = FtsReading(self.sw_id or 0, newest.counter, newest.channel_a,
                                 newest.channel_b, now)
            with self._latest_lock:
                self._latest = reading
        return new

    def _bad_bytes(self) -> int:
        return self._parser.garbage_bytes_total

    def latest(self) -> FtsReading | None:
        """The newest whole frame (None before the first)."""
        with self._latest_lock:
            return self._latest


class FtsFootReader:
    """The three amplifiers of one FTS -> the foot's wrench (eq. 3.4 with offset, S2).

    ``drivers`` are started amplifier drivers; their SW IDs say which I-beam each one
    measures (Table 4.1).  :meth:`wrench` uses the newest frame of each (the seed accepts
    the resulting jitter of up to one sample period, 0.8 ms, seed 4.7.1)."""

    def __init__(self, foot: Foot, drivers: list[FtsAmplifierDriver],
                 calibration: FtsCalibration):
        beams = {}
        for driver in drivers:
            if driver.spec is None:
                raise DeviceError(f"FTS amplifier on {driver.port} (SW ID {driver.sw_id}) is "
                                  "not in Table 4.1")
            if driver.spec.foot is not foot:
                raise DeviceError(f"FTS amplifier SW ID {driver.sw_id} on {driver.port} "
                                  f"belongs to the {driver.spec.foot.value} foot, not "
                                  f"the {foot.value}")
            beams[driver.spec.beam] = driver
        missing = sorted({1, 2, 3} - set(beams))
        if missing:
            raise DeviceError(f"{foot.value} FTS: no amplifier for I-beam(s) "
                              f"{', '.join(map(str, missing))} (Table 4.1)")
        self.foot = foot
        self.drivers = beams
        self.calibration = calibration

    def bridge_counts(self, max_age_s: float | None = None) -> np.ndarray | None:
        """[vb1 vs1 vb2 vs2 vb3 vs3] from the newest frames, or None if an amplifier has
        none (or, with ``max_age_s``, none that recent)."""
        now = time.monotonic()
        channels = {}
        for beam, driver in self.drivers.items():
            reading = driver.latest()
            if reading is None or (max_age_s is not None and
                                   now - reading.received_s > max_age_s):
                return None
            channels[beam] = (reading.shear_counts, reading.bending_counts)
        return bridge_vector(channels)

    def wrench(self, max_age_s: float | None = None) -> Wrench | None:
        counts = self.bridge_counts(max_age_s)
        if counts is None:
            return None
        w = self.calibration.wrench_from_counts(counts)
        return Wrench(w[:3], w[3:])
