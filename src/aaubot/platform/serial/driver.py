"""What the serial drivers share: opening a port, the read loop, the watchdog, states.

The read loop is seed 4.4.2's sensor server 2 for one device: read what arrived, hand
it to the protocol parser, and watch the time since the last whole sample.  After
``watchdog_timeout_s`` without one the driver reports the device SILENT (a log warning,
:attr:`DriverStatus.watchdog_trips`) and keeps listening; after ``give_up_after_s``
(seed: 5 s) it gives up (FAILED).  A read error (converter unplugged) ends in
DISCONNECTED.  No state change raises: callers read :meth:`status`.
"""

from __future__ import annotations

import abc
import logging
import threading
import time
from dataclasses import dataclass
from enum import Enum

import serial

from aaubot.errors import DeviceError

__all__ = ["DriverState", "DriverStatus", "SerialStreamDriver", "open_serial_port"]

log = logging.getLogger(__name__)


class DriverState(Enum):
    CLOSED = "closed"              # not started
    STARTING = "starting"          # port open, start-up handshake running
    STREAMING = "streaming"        # samples arrive
    SILENT = "silent"              # watchdog: no sample for watchdog_timeout_s
    FAILED = "failed"              # silent for give_up_after_s: loop ended
    DISCONNECTED = "disconnected"  # the port failed (unplugged): loop ended
    STOPPED = "stopped"            # stop() was called

    @property
    def alive(self) -> bool:
        return self in (DriverState.STREAMING, DriverState.SILENT)


@dataclass(frozen=True)
class DriverStatus:
    """A snapshot of a driver's health; counters since start."""

    port: str
    state: DriverState
    samples: int
    lost_samples: int       # counter gaps (frames the device sent that never arrived)
    sync_losses: int
    buffer_flushes: int
    bad_bytes: int          # bytes dropped by the parser (garbage, bad frames)
    watchdog_trips: int
    last_error: str | None
    last_sample_age_s: float | None


def open_serial_port(port: str, baudrate: int, timeout_s: float, what: str) -> serial.Serial:
    """Open ``port`` 8N1 without flow control (seed 4.7.2); :class:`DeviceError` names
    the device and the path when it cannot be opened."""
    try:
        return serial.Serial(port, baudrate=baudrate, bytesize=serial.EIGHTBITS,
                             parity=serial.PARITY_NONE, stopbits=serial.STOPBITS_ONE,
                             timeout=timeout_s, xonxoff=False, rtscts=False, dsrdtr=False,
                             exclusive=True)
    except (serial.SerialException, OSError, ValueError) as exc:
        raise DeviceError(f"cannot open the {what} port {port!r}: {exc}") from None


class SerialStreamDriver(abc.ABC):
    """Base of the FTS and IMU drivers: ``start()``, ``poll()``, thread, ``stop()``."""

    what = "serial device"
    baudrate = 115200

    def __init__(self, port: str, *, watchdog_timeout_s: float, give_up_after_s: float = 5.0,
                 poll_period_s: float = 0.002, reply_timeout_s: float = 0.5):
        if not 0 < watchdog_timeout_s < give_up_after_s:
            raise ValueError("need 0 < watchdog_timeout_s < give_up_after_s")
        self.port = port
        self.watchdog_timeout_s = watchdog_timeout_s
        self.give_up_after_s = give_up_after_s
        self.poll_period_s = poll_period_s
        self.reply_timeout_s = reply_timeout_s
        self._serial: serial.Serial | None = None
        self._state = DriverState.CLOSED
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop_event = threading.Event()
        self._last_sample_time: float | None = None
        self._started_time = 0.0
        self._last_error: str | None = None
        self.samples = 0
        self.lost_samples = 0
        self.sync_losses = 0
        self.buffer_flushes = 0
        self.watchdog_trips = 0

    # -- to implement -------------------------------------------------------------------
    @abc.abstractmethod
    def _handshake(self) -> None:
        """Bring the device from power-on to streaming (raise DeviceError on failure)."""

    @abc.abstractmethod
    def _consume(self, data: bytes, now: float) -> int:
        """Parse received bytes; returns the number of new whole samples."""

    @abc.abstractmethod
    def _bad_bytes(self) -> int:
        """Bytes the parser dropped so far."""

    def _send_stop(self) -> None:  # noqa: B027 - optional hook
        """Bytes that end streaming (best effort, port may be gone)."""

    # -- public -------------------------------------------------------------------------
    @property
    def state(self) -> DriverState:
        return self._state

    def start(self) -> None:
        """Open the port and run the start-up handshake; :class:`DeviceError` (port
        missing, device silent, wrong identity, refused) leaves the driver CLOSED."""
        if self._state is not DriverState.CLOSED:
            raise DeviceError(f"{self.what} on {self.port}: start() called in state "
                              f"{self._state.value}")
        self._serial = open_serial_port(self.port, self.baudrate, self.poll_period_s, self.what)
        self._state = DriverState.STARTING
        try:
            self._serial.reset_input_buffer()
            self._handshake()
        except DeviceError as exc:
            self._last_error = str(exc)
            self._close_port()
            self._state = DriverState.CLOSED
            raise
        except (serial.SerialException, OSError) as exc:
            self._close_port()
            self._state = DriverState.CLOSED
            raise DeviceError(f"{self.what} on {self.port}: port failed during start-up: "
                              f"{exc}") from None
        now = time.monotonic()
        self._started_time = now
        self._last_sample_time = None
        self._state = DriverState.STREAMING

    def poll(self, timeout_s: float | None = None) -> int:
        """Read what arrived (waiting up to ``timeout_s``, default one poll period),
        parse it and run the watchdog.  Returns the number of new samples."""
        ser = self._serial
        if ser is None or not self._state.alive:
            return 0
        try:
            timeout = self.poll_period_s if timeout_s is None else timeout_s
            if ser.timeout != timeout:  # pyserial reconfigures the port (termios) on every
                ser.timeout = timeout  # set: per poll that was most of a reader's CPU
            data = ser.read(1)
            if data:
                waiting = ser.in_waiting
                if waiting:
                    data += ser.read(waiting)
        except (serial.SerialException, OSError, TypeError) as exc:
            # TypeError: pyserial's fd vanished under a concurrent close
            self._disconnected(exc)
            return 0
        now = time.monotonic()
        new = self._consume(data, now) if data else 0
        if new:
            self.samples += new
            self._last_sample_time = now
            if self._state is DriverState.SILENT:
                log.warning("%s on %s: data again after silence", self.what, self.port)
                self._state = DriverState.STREAMING
        else:
            self._watchdog(now)
        return new

    def _watchdog(self, now: float) -> None:
        since = self._last_sample_time if self._last_sample_time is not None \
            else self._started_time
        silent_s = now - since
        if silent_s > self.give_up_after_s:
            self._last_error = (f"no data from the {self.what} on {self.port} for "
                                f"{silent_s:.1f} s (limit {self.give_up_after_s:g} s)")
            log.error("%s", self._last_error)
            self._state = DriverState.FAILED
            self._close_port()
        elif silent_s > self.watchdog_timeout_s and self._state is DriverState.STREAMING:
            self.watchdog_trips += 1
            self._last_error = (f"watchdog: no data from the {self.what} on {self.port} "
                                f"for {silent_s * 1e3:.0f} ms")
            log.warning("%s", self._last_error)
            self._state = DriverState.SILENT

    def _disconnected(self, exc: BaseException) -> None:
        self._last_error = f"{self.what} on {self.port} disconnected: {exc}"
        log.error("%s", self._last_error)
        self._state = DriverState.DISCONNECTED
        self._close_port()

    def run(self) -> None:
        """Poll until stopped or the device is lost (thread body)."""
        while not self._stop_event.is_set() and self._state.alive:
            self.poll()

    def start_thread(self) -> threading.Thread:
        """Run :meth:`run` in a daemon thread (after :meth:`start`)."""
        self._thread = threading.Thread(target=self.run, daemon=True,
                                        name=f"{self.what}-{self.port}")
        self._thread.start()
        return self._thread

    def request_stop(self) -> None:
        """Ask the reader thread to end without waiting for it (see :meth:`stop`); lets a
        server stop many drivers at once instead of one join after the other."""
        self._stop_event.set()

    def stop(self) -> None:
        """End streaming (best effort) and close; safe in any state."""
        self._stop_event.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        if self._serial is not None:
            try:
                self._send_stop()
            except (serial.SerialException, OSError):
                pass
        self._close_port()
        if self._state.alive or self._state in (DriverState.STARTING, DriverState.CLOSED):
            self._state = DriverState.STOPPED

    def __enter__(self) -> SerialStreamDriver:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def progress(self) -> tuple[int, DriverState, int]:
        """Cheap: (samples, state, lost samples): whether anything changed since a look."""
        return self.samples, self._state, self.lost_samples

    def status(self) -> DriverStatus:
        age = None if self._last_sample_time is None else time.monotonic() - \
            self._last_sample_time
        return DriverStatus(self.port, self._state, self.samples, self.lost_samples,
                            self.sync_losses, self.buffer_flushes, self._bad_bytes(),
                            self.watchdog_trips, self._last_error, age)

    # -- helpers ------------------------------------------------------------------------
    def _close_port(self) -> None:
        ser = self._serial
        self._serial = None
        if ser is not None:
            try:
                ser.close()
            except (serial.SerialException, OSError):
                pass

    def _write(self, data: bytes) -> None:
        assert self._serial is not None
        self._serial.write(data)
        self._serial.flush()

    def _read_some(self, deadline: float) -> bytes:
        """Bytes received before ``deadline`` (monotonic), b"" on timeout."""
        assert self._serial is not None
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return b""
        self._serial.timeout = min(remaining, 0.05)
        data = self._serial.read(1)
        if data and self._serial.in_waiting:
            data += self._serial.read(self._serial.in_waiting)
        return data
