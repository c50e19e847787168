"""Emulated Xsens MTi on a pseudo-terminal (seed 3.8; PROTOCOLS.md).

Powers up measuring with the default output configuration (as an MTi that got no
WakeUpAck), answers GoToConfig, SetOutputConfiguration, GoToMeasurement and Reset,
replies ERROR to anything else, and in measurement streams MTData2 at the configured
rate (200 Hz by default, seed 3.8) from an :data:`~aaubot.platform.serial.sources.ImuSource`.
Each item is sent at its own configured rate (an item at rate r goes in every
(packet rate / r)-th packet); counter and sample-time-fine go with every packet.

Lockstep (``clock=`` given, the platform emulation): no wall-clock streaming; packet n of
a measurement started at model time ``t0`` has the sample time ``t0 + n / rate`` and is
written by :meth:`XsensEmulator.emit_until` once the model time reaches it (200 Hz with a
4 ms control period: 0.8 packets per period, by simulated time), from
``source(sample time)``.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from aaubot.errors import ProtocolError
from aaubot.platform.serial.pty import PseudoTerminal, unread_bytes
from aaubot.platform.serial.sources import ImuSource, synthetic_imu_source
from aaubot.platform.serial.xsens import (
    EVERY_PACKET,
    SAMPLE_TIME_FINE_HZ,
    DataId,
    MtData2,
    OutputSetting,
    ReceivedMessage,
    XbusParser,
    XsensErrorCode,
    XsensMid,
    decode_output_configuration,
    default_output_configuration,
    encode_message,
    encode_mtdata2,
)

__all__ = ["XsensEmulator", "MAX_OUTPUT_RATE_HZ"]

MAX_OUTPUT_RATE_HZ = 400
"""Item rates must divide this (the emulated device's internal rate)."""

_SUPPORTED_IDS = {DataId.PACKET_COUNTER, DataId.SAMPLE_TIME_FINE, DataId.QUATERNION,
                  DataId.RATE_OF_TURN, DataId.ACCELERATION}


class XsensEmulator:
    """One MTi.  ``start()`` opens the pty (``port_path``); ``close()`` unplugs it;
    ``freeze()`` silences it with the port still present.

    ``clock``: None = free-running on the wall clock; a model clock = lockstep, packets
    only through :meth:`emit_until`."""

    #: slack when comparing sample times with the model time (float sums of periods)
    TIME_EPS_S = 1e-9

    def __init__(self, source: ImuSource | None = None, *, write_period_s: float = 0.005,
                 clock: Callable[[], float] | None = None):
        self.clock = clock
        self._lock = threading.RLock()
        self.source = source or synthetic_imu_source()
        self.write_period_s = write_period_s
        self.config: tuple[OutputSetting, ...] = default_output_configuration()
        self.measuring = True
        self.packets_sent = 0
        self.messages_received = 0
        self._pty: PseudoTerminal | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._frozen = threading.Event()
        self._parser = XbusParser()
        self._tx = bytearray()
        self._power_on = self._now()
        self._t0 = self._power_on
        self._n = 0

    def _now(self) -> float:
        return time.monotonic() if self.clock is None else self.clock()

    @property
    def present(self) -> bool:
        """The port is there (started and not unplugged)."""
        return self._pty is not None and not self._pty.closed

    @property
    def closed(self) -> bool:
        return not self.present

    @property
    def packets_emitted(self) -> int:
        """Packets of the current measurement so far (counter of the last: this - 1)."""
        return self._n

    def unread_bytes(self) -> int:
        """Bytes emitted that the driver has not read yet (:func:`pty.unread_bytes`)."""
        return unread_bytes(self._pty, self._tx)

    def emit_until(self, t_s: float) -> int:
        """Lockstep: write every packet with sample time <= ``t_s`` (model time) not out
        yet; returns how many.  Nothing outside measurement, frozen or unplugged."""
        if self.clock is None:
            raise RuntimeError("emit_until needs a model clock (clock=...)")
        with self._lock:
            if not self.measuring or self._frozen.is_set() or not self.present:
                return 0
            before = self._n
            self._emit_due(t_s)
            self._write_tx()
            return self._n - before

    def _emit_due(self, now: float) -> None:
        eps = self.TIME_EPS_S if self.clock is not None else 0.0
        due = int((now - self._t0 + eps) * self.packet_rate_hz) + 1
        while self._n < due:
            self._tx += self._packet(self._n)
            self._n += 1
            self.packets_sent += 1

    def _write_tx(self) -> None:
        pty = self._pty
        if self._tx and pty is not None:
            written = pty.write(bytes(self._tx))
            del self._tx[:written]
            if len(self._tx) > 65536:   # nobody reads: an overrun host buffer
                del self._tx[:-65536]

    @property
    def port_path(self) -> str:
        if self._pty is None:
            raise RuntimeError("emulator not started")
        return self._pty.slave_path

    def start(self) -> XsensEmulator:
        self._pty = PseudoTerminal.open()
        self._power_on = self._t0 = self._now()
        self._thread = threading.Thread(target=self._run, name="xsens-emu", daemon=True)
        self._thread.start()
        return self

    def freeze(self) -> None:
        self._frozen.set()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self._pty is not None:
            self._pty.close()

    def __enter__(self) -> XsensEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- behaviour ----------------------------------------------------------------------
    @property
    def packet_rate_hz(self) -> int:
        rates = [s.rate_hz for s in self.config if s.rate_hz != EVERY_PACKET]
        return max(rates) if rates else 100

    def _reply(self, mid: int, data: bytes = b"") -> None:
        self._tx += encode_message(mid, data)

    def _error(self, code: XsensErrorCode) -> None:
        self._reply(XsensMid.ERROR, bytes([code]))

    def _start_measuring(self) -> None:
        self.measuring = True
        self._t0 = self._now()
        self._n = 0

    def _answer(self, mid: int, data: bytes) -> None:
        if mid == XsensMid.GOTO_CONFIG:
            self.measuring = False
            self._reply(XsensMid.GOTO_CONFIG_ACK)
        elif mid == XsensMid.GOTO_MEASUREMENT:
            self._reply(XsensMid.GOTO_MEASUREMENT_ACK)
            self._start_measuring()
        elif mid == XsensMid.WAKE_UP_ACK:
            self.measuring = False
        elif mid == XsensMid.RESET:
            self._reply(XsensMid.RESET_ACK)
            self.config = default_output_configuration()
            self._power_on = self._now()
            self._start_measuring()
        elif mid == XsensMid.SET_OUTPUT_CONFIGURATION:
            if self.measuring:
                self._error(XsensErrorCode.INVALID_MESSAGE)
                return
            try:
                settings = decode_output_configuration(data)
            except ProtocolError:
                self._error(XsensErrorCode.INVALID_PARAMETER)
                return
            for s in settings:
                if s.data_id not in _SUPPORTED_IDS or not (
                        s.rate_hz == EVERY_PACKET or
                        (0 < s.rate_hz <= MAX_OUTPUT_RATE_HZ and
                         MAX_OUTPUT_RATE_HZ % s.rate_hz == 0)):
                    self._error(XsensErrorCode.INVALID_PARAMETER)
                    return
            if not settings:
                self._error(XsensErrorCode.INVALID_PARAMETER)
                return
            self.config = settings
            self._reply(XsensMid.SET_OUTPUT_CONFIGURATION_ACK, data)
        else:
            self._error(XsensErrorCode.INVALID_MESSAGE)

    def _packet(self, n: int) -> bytes:
        rate = self.packet_rate_hz
        t = n / rate
        # free-running: time since the measurement start; lockstep: model time
        imu = self.source(self._t0 + t if self.clock is not None else t)
        fields: dict = {}
        for s in self.config:
            if s.rate_hz != EVERY_PACKET and n % (rate // s.rate_hz):
                continue
            if s.data_id == DataId.PACKET_COUNTER:
                fields["packet_counter"] = n & 0xFFFF
            elif s.data_id == DataId.SAMPLE_TIME_FINE:
                since_power_on = self._t0 - self._power_on + t
                fields["sample_time_fine"] = int(round(since_power_on * SAMPLE_TIME_FINE_HZ))
            elif s.data_id == DataId.QUATERNION:
                fields["quaternion_wxyz"] = tuple(float(v) for v in imu.orientation_wxyz)
            elif s.data_id == DataId.RATE_OF_TURN:
                fields["rate_of_turn_rad_s"] = tuple(float(v) for v in imu.rate_of_turn_rad_s)
            elif s.data_id == DataId.ACCELERATION:
                fields["acceleration_m_s2"] = tuple(float(v) for v in imu.acceleration_m_s2)
        return encode_message(XsensMid.MTDATA2, encode_mtdata2(MtData2(**fields)))

    def _run(self) -> None:
        pty = self._pty
        assert pty is not None
        while not self._stop.is_set():
            if self._frozen.is_set():
                self._stop.wait(0.01)
                continue
            data = pty.read(self.write_period_s)
            with self._lock:
                if data:
                    for event in self._parser.feed(data):
                        if isinstance(event, ReceivedMessage):
                            self.messages_received += 1
                            self._answer(event.message.mid, event.message.data)
                if self.measuring and self.clock is None:
                    self._emit_due(time.monotonic())
                self._write_tx()
