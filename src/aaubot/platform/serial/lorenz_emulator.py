"""Emulated Lorenz strain-gauge amplifier on a pseudo-terminal (seed 4.7).

Answers the start-up telegrams (hello, restart -> hello with the SW ID of Table 4.1,
read raw, read/write config, go to special mode) and streams SOSM frames at the
requested rate from a :data:`~aaubot.platform.serial.sources.BridgeSource`: the signals
are converted to counts (full scale :data:`AMPLIFIER_FULL_SCALE_MV_PER_V`), seeded
Gaussian noise is added, and the result is rounded and clipped to 16 bits.

Frames are written in batches every ``write_period_s`` (a USB serial converter hands
bytes over in such batches; 2 ms by default), each frame timed on the sample clock
``t_k = k / rate``.  When the reader does not take the bytes, up to
``tx_backlog_limit_bytes`` wait; beyond that the oldest bytes are lost, as in an
overrun host buffer, and the driver sees counter gaps.

Lockstep (``clock=`` given, the platform emulation): the emulator does not stream on the
wall clock.  ``clock()`` is the model time; the SOSM start fixes the stream origin
``t0 = clock()``, frame k has the sample time ``t0 + k / rate``, and
:meth:`LorenzAmplifierEmulator.emit_until` writes exactly the frames whose sample time
is <= t (1250 S/s: 5 frames per 4 ms control period), each from ``source(sample time)``.
So a run is the same frame for frame whatever the machine's load.  The stream origin lies
:data:`LOCKSTEP_PREROLL_FRAMES` - 1 sample periods before the SOSM start (the amplifier
streamed during the rest of the start-up): the first ``emit_until`` at the start time
hands the host enough frames to find the SOSM counter (three counting counters, or
the parser's 12-frame ambiguity window) instead of one frame it cannot place.
"""

from __future__ import annotations

import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from aaubot.errors import ProtocolError
from aaubot.platform.serial.lorenz import (
    BROADCAST_ADDRESS,
    STX,
    LorenzCommand,
    LorenzError,
    LorenzStreamParser,
    ReceivedTelegram,
    SosmChannels,
    StreamIssue,
    StreamIssueKind,
    Telegram,
    encode_sosm_frame,
    parse_sosm_start_parameters,
)
from aaubot.platform.serial.pty import PseudoTerminal, unread_bytes
from aaubot.platform.serial.sources import BridgeSource, constant_bridge_source, mv_per_v_to_counts

__all__ = ["LorenzAmplifierEmulator", "EmulatorStats", "CONFIG_BLOCK_BYTES",
           "LOCKSTEP_PREROLL_FRAMES"]

LOCKSTEP_PREROLL_FRAMES = LorenzStreamParser.AMBIGUITY_WINDOW_BYTES // 5
"""Lockstep: frames due at the SOSM start (12: the host parser's longest sync search)."""

CONFIG_BLOCK_BYTES = 32
"""Size of one configuration block (open implementation reads 33 parameters: the block
number and 32 data bytes).  The emulator's block 0 holds HW ID (U16) and SW ID (U8);
the real layout is not known (S1)."""


@dataclass
class EmulatorStats:
    frames_sent: int = 0
    bytes_dropped: int = 0
    telegrams_received: int = 0
    bad_telegrams: int = 0


class LorenzAmplifierEmulator:
    """One amplifier.  ``start()`` opens the pty (``port_path``), ``close()`` unplugs it,
    ``freeze()`` makes the device silent with the port still present.

    ``clock``: None = free-running (frames on the wall clock, the throughput test);
    a model clock = lockstep: frames only through :meth:`emit_until`."""

    #: slack when comparing sample times with the model time (float sums of periods)
    TIME_EPS_S = 1e-9

    def __init__(self, sw_id: int, hw_id: int = 0, source: BridgeSource | None = None, *,
                 noise_counts_rms: float = 2.0, seed: int = 0, write_period_s: float = 0.002,
                 boot_time_s: float = 0.005, tx_backlog_limit_bytes: int = 4096,
                 clock: Callable[[], float] | None = None):
        if not 0 < sw_id < 256:
            raise ValueError(f"SW ID {sw_id} is not in 1..255")
        self.sw_id = sw_id
        self.hw_id = hw_id
        self.source = source or constant_bridge_source()
        self.noise_counts_rms = noise_counts_rms
        self.write_period_s = write_period_s
        self.boot_time_s = boot_time_s
        self.tx_backlog_limit_bytes = tx_backlog_limit_bytes
        self.stats = EmulatorStats()
        self._rng = np.random.default_rng(seed)
        self._pty: PseudoTerminal | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._frozen = threading.Event()
        self._frozen_ack = threading.Event()  # the writer thread has seen the freeze
        self._parser = LorenzStreamParser(sosm=False, max_backlog_bytes=None)
        self._tx = bytearray()
        self._config = {0: struct.pack(">HB", hw_id & 0xFFFF, sw_id).ljust(CONFIG_BLOCK_BYTES,
                                                                             b"\0")}
        self._streaming = False
        self._stx_run = 0
        self._hello_due: float | None = None
        self._rate = 1250
        self._channels = SosmChannels.BOTH
        self._frames_left = 0
        self._t0 = 0.0
        self._k = 0
        self.clock = clock
        self._lock = threading.RLock()  # lockstep: emit_until runs in the caller's thread

    # -- lifecycle ----------------------------------------------------------------------
    @property
    def port_path(self) -> str:
        if self._pty is None:
            raise RuntimeError("emulator not started")
        return self._pty.slave_path

    @property
    def streaming(self) -> bool:
        return self._streaming

    @property
    def present(self) -> bool:
        """The port is there (started and not unplugged)."""
        return self._pty is not None and not self._pty.closed

    @property
    def closed(self) -> bool:
        return not self.present

    @property
    def frames_emitted(self) -> int:
        """Frames of the current stream so far (its SOSM counter is this - 1, mod 256)."""
        return self._k

    def unread_bytes(self) -> int:
        """Bytes emitted that the driver has not read yet (:func:`pty.unread_bytes`)."""
        return unread_bytes(self._pty, self._tx)

    def emit_until(self, t_s: float) -> int:
        """Lockstep: write every frame with sample time <= ``t_s`` (model time) that is not
        out yet; returns how many.  Nothing while not streaming, frozen or unplugged."""
        if self.clock is None:
            raise RuntimeError("emit_until needs a model clock (clock=...)")
        with self._lock:
            if not self._streaming or self._frozen.is_set() or not self.present:
                return 0
            before = self._k
            self._stream_due(t_s)
            self._flush_tx()
            return self._k - before

    def start(self) -> LorenzAmplifierEmulator:
        self._pty = PseudoTerminal.open()
        self._thread = threading.Thread(target=self._run, name=f"lorenz-emu-{self.sw_id}",
                                        daemon=True)
        self._thread.start()
        return self

    def freeze(self) -> None:
        """The device stops answering and streaming (e.g. lost its supply).  Returns once the
        writer thread has seen it (at most 1 s), so ``stats`` no longer change: a writer
        that fell behind on a starved host would otherwise still flush frames it owed."""
        self._frozen.set()
        t = self._thread
        if t is not None and t.is_alive() and t is not threading.current_thread():
            self._frozen_ack.wait(1.0)

    def close(self) -> None:
        """Unplug: stop and close the pty; the driver's next read fails."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self._pty is not None:
            self._pty.close()

    def __enter__(self) -> LorenzAmplifierEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- device behaviour ---------------------------------------------------------------
    def _send(self, command: int, parameters: bytes = b"", to: int = 0xFF) -> None:
        self._tx += Telegram(command, to, self.sw_id, parameters).encode()

    def _sample(self, t: float) -> tuple[int, int]:
        a, b = self.source(t)
        noise = self._rng.standard_normal(2) * self.noise_counts_rms
        ca = int(np.clip(round(mv_per_v_to_counts(a) + noise[0]), -32768, 32767))
        cb = int(np.clip(round(mv_per_v_to_counts(b) + noise[1]), -32768, 32767))
        if self._channels is SosmChannels.A:
            cb = 0
        elif self._channels is SosmChannels.B:
            ca = 0
        return ca, cb

    def _handle(self, data: bytes) -> None:
        """Three 0x02 in a row stop the stream (PROTOCOLS.md, unverified) and, when idle,
        clear a half-received telegram (the emulator's choice; S1)."""
        start = 0
        for i, b in enumerate(data):
            self._stx_run = self._stx_run + 1 if b == STX else 0
            if self._stx_run == 3:
                self._streaming = False
                self._stx_run = 0
                self._parser = LorenzStreamParser(sosm=False, max_backlog_bytes=None)
                start = i + 1
        if self._streaming:
            return  # nothing else is understood while streaming
        for event in self._parser.feed(data[start:]):
            if isinstance(event, StreamIssue) and event.kind is StreamIssueKind.BAD_TELEGRAM:
                self.stats.bad_telegrams += 1
                self._send(LorenzCommand.NACK, bytes([LorenzError.BAD_CHECKSUM]))
            elif isinstance(event, ReceivedTelegram):
                self.stats.telegrams_received += 1
                self._answer(event.telegram)

    def _answer(self, tg: Telegram) -> None:
        if tg.address_to not in (self.sw_id, BROADCAST_ADDRESS):
            return
        to = tg.address_from
        cmd = tg.command
        if cmd == LorenzCommand.HELLO:
            self._send(LorenzCommand.HELLO, bytes([self.sw_id]), to)
        elif cmd == LorenzCommand.RESTART:
            self._streaming = False
            self._hello_due = time.monotonic() + self.boot_time_s
        elif cmd == LorenzCommand.READ_RAW:
            a, b = self._sample(self._now())
            raw = struct.pack(">hh", a, b)
            self._send(LorenzCommand.READ_RAW, raw + raw + b"\0", to)
        elif cmd == LorenzCommand.READ_CONFIG:
            if len(tg.parameters) != 1:
                self._send(LorenzCommand.NACK, bytes([LorenzError.BAD_PARAMETER_SIZE]), to)
                return
            block = tg.parameters[0]
            data = self._config.get(block, bytes(CONFIG_BLOCK_BYTES))
            self._send(LorenzCommand.READ_CONFIG, bytes([block]) + data, to)
        elif cmd == LorenzCommand.WRITE_CONFIG:
            if len(tg.parameters) != 1 + CONFIG_BLOCK_BYTES:
                self._send(LorenzCommand.NACK, bytes([LorenzError.BAD_PARAMETER_SIZE]), to)
                return
            self._config[tg.parameters[0]] = tg.parameters[1:]
            self._send(LorenzCommand.ACK, b"", to)
        elif cmd == LorenzCommand.GOTO_SPECIAL_MODE:
            try:
                rate, count, channels = parse_sosm_start_parameters(tg.parameters)
            except ProtocolError:
                self._send(LorenzCommand.NACK, bytes([LorenzError.BAD_PARAMETER]), to)
                return
            self._send(LorenzCommand.ACK, b"", to)
            self._rate = int(rate)
            self._channels = channels
            self._frames_left = count
            self._t0 = self._now()
            if self.clock is not None:
                self._t0 -= (LOCKSTEP_PREROLL_FRAMES - 1) / self._rate
            self._k = 0
            self._streaming = True
            self._stx_run = 0
        else:
            self._send(LorenzCommand.NACK, bytes([LorenzError.BAD_COMMAND]), to)

    def _now(self) -> float:
        return time.monotonic() if self.clock is None else self.clock()

    def _stream_due(self, now: float) -> None:
        lockstep = self.clock is not None
        eps = self.TIME_EPS_S if lockstep else 0.0
        due = int((now - self._t0 + eps) * self._rate) + 1
        frames = []
        while self._k < due and self._streaming:
            # free-running: time since the stream start; lockstep: model time
            t = self._t0 + self._k / self._rate if lockstep else self._k / self._rate
            a, b = self._sample(t)
            frames.append(encode_sosm_frame(a, b, self._k & 0xFF))
            self._k += 1
            self.stats.frames_sent += 1
            if self._frames_left:
                self._frames_left -= 1
                if self._frames_left == 0:
                    self._streaming = False
        self._tx += b"".join(frames)

    def _flush_tx(self) -> None:
        assert self._pty is not None
        if self._tx:
            written = self._pty.write(bytes(self._tx))
            del self._tx[:written]
        excess = len(self._tx) - self.tx_backlog_limit_bytes
        if excess > 0:
            del self._tx[:excess]
            self.stats.bytes_dropped += excess

    def _run(self) -> None:
        pty = self._pty
        assert pty is not None
        while not self._stop.is_set():
            if self._frozen.is_set():
                self._frozen_ack.set()
                self._stop.wait(0.01)
                continue
            wait = self.write_period_s if (self._streaming or self._tx) else 0.02
            if self._hello_due is not None:
                wait = min(wait, max(0.0, self._hello_due - time.monotonic()))
            data = pty.read(wait)
            with self._lock:
                if data:
                    self._handle(data)
                now = time.monotonic()
                if self._hello_due is not None and now >= self._hello_due:
                    self._hello_due = None
                    self._parser = LorenzStreamParser(sosm=False, max_backlog_bytes=None)
                    self._send(LorenzCommand.HELLO, bytes([self.sw_id]))
                if self._streaming and self.clock is None:
                    self._stream_due(now)
                self._flush_tx()
