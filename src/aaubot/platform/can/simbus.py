"""Simulated CAN buses that take the wire's time (in-process).

Each :class:`SimulatedCanBus` serialises frames: a frame occupies the bus for its exact
bit length (:func:`aaubot.platform.can.timing.frame_bits`, stuffing and intermission
included) at 1 Mbit/s; when the bus goes idle, every transmitter presents its next frame
and the lowest identifier wins arbitration (CAN's dominant-0 wired-AND).  Receivers get
the frame at the end of its EOF, timestamped with that model time.

Time comes from a :class:`CanScheduler`, shared by all buses of one run:

* simulated time (``realtime=False``): an event loop the caller advances with
  :meth:`CanScheduler.run_until`; deterministic, no threads;
* real time (``realtime=True``): the same event loop in a thread that follows the
  monotonic clock.  Frames from other threads are stamped with the clock when sent; the
  bus model stays exact even when the thread wakes late (it replays arbitration in model
  time), and :meth:`CanScheduler.wait_processed` lets a consumer wait until the
  emulation has caught up with a given time, so emulation lag is never counted as bus time.

:class:`SimCanEndpoint` is a python-can :class:`can.BusABC`, so ``canopen`` and any
python-can code can use a simulated bus; besides the usual ``recv()`` queue it offers
synchronous listeners (no thread hop) for the emulators and the driver.
"""

from __future__ import annotations

import heapq
import itertools
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import can

from aaubot.platform.can.timing import BITRATE_BPS, IFS_BITS, frame_bits

RECENT_SAMPLES = 16_384
"""Timing statistics (emulation lag, hub delivery latency) keep the last this many
samples: bounded memory however long the platform runs (issue 13's soak)."""


class CanScheduler:
    """The clock and event queue of a set of simulated buses."""

    def __init__(self, realtime: bool = False, start_time_s: float | None = None):
        self.realtime = realtime
        self._heap: list[tuple[float, int, Callable[[], None]]] = []
        self._seq = itertools.count()
        self._lock = threading.RLock()
        self._cond = threading.Condition(self._lock)
        self._thread: threading.Thread | None = None
        self._running = False
        self.now = (time.monotonic() if realtime else 0.0) if start_time_s is None \
            else start_time_s
        self._tid: int | None = None  # the event loop thread's ident while it runs
        self._waiting = 0  # threads blocked in wait_processed / wait_idle
        # real time: wall clock - event time per event, the last RECENT_SAMPLES of them
        self.lag_samples_s: deque[float] = deque(maxlen=RECENT_SAMPLES)
        self.errors: list[BaseException] = []

    # ---- time --------------------------------------------------------------------------
    def time(self) -> float:
        """Current time for a new event: model time in simulation; in real time the
        monotonic clock (never before the last processed event)."""
        if not self.realtime or threading.get_ident() == self._tid:
            return self.now  # simulated (also free-running) time, or inside an event
        return max(time.monotonic(), self.now)

    def processed_time(self) -> float:
        """The time up to which every event has run: in real time the monotonic clock,
        or the first event still queued if the emulation lags behind it; in simulated
        time the model clock.  What a node can know of the bus at this moment."""
        if not self.realtime:
            return self.now
        wall = time.monotonic()
        heap = self._heap
        if heap and heap[0][0] < wall:
            return max(heap[0][0], self.now)
        return max(wall, self.now)

    @property
    def lock(self) -> threading.RLock:
        return self._lock

    # ---- events ------------------------------------------------------------------------
    def call_at(self, t: float, fn: Callable[[], None]) -> None:
        with self._lock:  # the condition's own lock (a Condition's `with` is Python code)
            heapq.heappush(self._heap, (t, next(self._seq), fn))
            if self._tid is not None and threading.get_ident() != self._tid:
                self._cond.notify_all()  # wake the loop: an event from another thread
            # (the loop looks at the heap again after every event it runs itself)

    def _run_one(self) -> None:
        t, _, fn = heapq.heappop(self._heap)
        self.now = max(self.now, t)
        try:
            fn()
        except Exception as exc:  # an emulator bug must not stop the buses silently
            self.errors.append(exc)

    def run_until(self, t_end: float, stop: Callable[[], bool] | None = None) -> None:
        """Simulated time: process every event up to ``t_end``, then set the clock to it.
        With ``stop``: return as soon as ``stop()`` is true after an event (clock = that
        event's time)."""
        if self.realtime or self._thread is not None:
            raise RuntimeError("run_until is for simulated time without a running thread")
        with self._lock:
            while self._heap and self._heap[0][0] <= t_end:
                self._run_one()
                if stop is not None and stop():
                    return
            self.now = max(self.now, t_end)

    def run_pending(self) -> None:
        """Simulated time: process events until the queue is empty."""
        with self._lock:
            while self._heap:
                self._run_one()

    # ---- real time ---------------------------------------------------------------------
    def start(self) -> CanScheduler:
        """Run the event loop in a thread: following the monotonic clock (real time), or,
        for a simulated-time scheduler, free-running (each event as soon as it is due in
        model time; used while blocking clients such as an SDO configuration talk to the
        emulators).  :meth:`stop` returns a simulated scheduler to :meth:`run_until`."""
        if self._thread is None:
            self._running = True
            self._thread = threading.Thread(
                target=self._loop if self.realtime else self._free_loop,
                name="can-scheduler", daemon=True)
            self._thread.start()
        return self

    def _free_loop(self) -> None:
        self._tid = threading.get_ident()
        with self._cond:
            while self._running:
                if not self._heap:
                    self._cond.notify_all()
                    self._cond.wait(0.05)
                    continue
                self._run_one()
                if self._waiting:
                    self._cond.notify_all()

    def wait_idle(self, timeout_s: float = 1.0) -> bool:
        """Block until no event is queued (free-running or real-time thread)."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            self._waiting += 1
            try:
                while self._heap:
                    if time.monotonic() > deadline:
                        return False
                    self._cond.wait(0.01)
            finally:
                self._waiting -= 1
        return True

    @property
    def running(self) -> bool:
        """True while the event loop runs in its thread."""
        return self._thread is not None

    def stop(self) -> None:
        with self._cond:
            self._running = False
            self._cond.notify_all()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        self._thread = None
        self._tid = None

    def _loop(self) -> None:
        self._tid = threading.get_ident()
        heap = self._heap
        lag = self.lag_samples_s
        monotonic = time.monotonic
        with self._cond:
            while self._running:
                if not heap:
                    self._cond.notify_all()
                    self._cond.wait(0.1)
                    continue
                t_next = heap[0][0]
                wall = monotonic()
                if t_next > wall:
                    self._cond.notify_all()  # caught up: wake wait_processed
                    self._cond.wait(t_next - wall)
                    continue
                lag.append(wall - t_next)
                self._run_one()
                if self._waiting:
                    self._cond.notify_all()

    def wait_processed(self, t: float, timeout_s: float = 1.0) -> bool:
        """Real time: block until every event up to ``t`` has run (and the clock passed
        ``t``).  Simulated time: run them.  Returns False on timeout."""
        if not self.realtime:
            if self._thread is not None:
                return self.wait_idle(timeout_s)
            self.run_until(max(t, self.now))
            return True
        deadline = time.monotonic() + timeout_s
        with self._cond:
            self._waiting += 1
            try:
                while True:
                    wall = time.monotonic()
                    if wall >= t and (not self._heap or self._heap[0][0] > t):
                        return True
                    if wall > deadline:
                        return False
                    self._cond.wait(min(0.01, max(1e-5, deadline - wall)))
            finally:
                self._waiting -= 1


class _Pending:
    """A frame waiting for the bus (``aid``: its identifier, read on every arbitration)."""

    __slots__ = ("t_submit", "seq", "msg", "transmitter", "aid")

    def __init__(self, t_submit: float, seq: int, msg: can.Message, transmitter: str):
        self.t_submit = t_submit
        self.seq = seq
        self.msg = msg
        self.transmitter = transmitter
        self.aid = msg.arbitration_id


@dataclass
class BusStats:
    frames: int = 0
    busy_s: float = 0.0
    collisions: int = 0
    replaced: int = 0
    per_id: dict[int, int] = field(default_factory=dict)


@dataclass(frozen=True)
class TraceRecord:
    """A frame as it crossed the bus: start and end of transmission (s), sender, frame."""

    t_start_s: float
    t_end_s: float
    transmitter: str
    arbitration_id: int
    data: bytes
    is_remote_frame: bool = False


class SimulatedCanBus:
    """One CAN bus: arbitration by lowest identifier, each frame busy for its exact bits."""

    def __init__(self, scheduler: CanScheduler, name: str = "can0",
                 bitrate_bps: int = BITRATE_BPS, trace: bool = False):
        self.scheduler = scheduler
        self.name = name
        self.bitrate_bps = bitrate_bps
        self._queues: dict[str, list[_Pending]] = {}
        self._fifo: dict[str, bool] = {}
        self._fifo_q: dict[str, bool] = {}  # per queue: FIFO (else priority mailboxes)
        self._endpoints: list[SimCanEndpoint] = []
        self._receivers: dict[str | None, tuple] = {}  # transmitter -> ((endpoint, own),..)
        self._busy_until = scheduler.now
        self._arbitration_scheduled = False
        self._seq = itertools.count()
        self.stats = BusStats()
        self.trace: list[TraceRecord] | None = [] if trace else None

    # ---- wiring ------------------------------------------------------------------------
    def attach(self, endpoint: SimCanEndpoint) -> None:
        with self.scheduler.lock:
            if endpoint not in self._endpoints:
                self._endpoints.append(endpoint)
            self._receivers = {}

    def detach(self, endpoint: SimCanEndpoint) -> None:
        with self.scheduler.lock:
            if endpoint in self._endpoints:
                self._endpoints.remove(endpoint)
            self._receivers = {}
            for name in [n for n in self._queues if n.startswith(endpoint.name + "/")
                         or n == endpoint.name]:
                self._queues[name].clear()

    def set_fifo(self, transmitter: str, fifo: bool) -> None:
        """FIFO transmitters send in submission order (e.g. a USB-CAN adapter);
        the others send their lowest pending identifier first (priority mailboxes)."""
        self._fifo[transmitter] = fifo
        if transmitter in self._queues:
            self._fifo_q[transmitter] = fifo

    # ---- transmission ------------------------------------------------------------------
    def submit(self, msg: can.Message, transmitter: str, delay_s: float = 0.0,
               replace_pending: bool = False, at: float | None = None) -> bool:
        """Queue ``msg`` for transmission by ``transmitter``.

        ``replace_pending``: a not yet started frame of this transmitter with the same
        identifier is overwritten (a CAN mailbox update); returns True if one was.
        ``at``: the sender's own clock reading (another process); the frame is queued at
        ``max(at, now)`` - the bus never goes back in time."""
        if msg.is_extended_id or msg.arbitration_id > 0x7FF:
            raise ValueError(f"only CAN 2.0A frames are modelled, got id "
                             f"{msg.arbitration_id:#x}")
        msg = can.Message(arbitration_id=msg.arbitration_id, data=bytes(msg.data),
                          is_extended_id=False, is_remote_frame=msg.is_remote_frame,
                          dlc=msg.dlc)  # our copy: timestamp and channel are set on delivery
        return self.submit_owned(msg, transmitter, delay_s, replace_pending, at)

    def submit_owned(self, msg: can.Message, transmitter: str, delay_s: float = 0.0,
                     replace_pending: bool = False, at: float | None = None) -> bool:
        """:meth:`submit` without the copy, for a sender that hands the message over (a
        fresh standard frame it never touches again: the bus sets its timestamp and
        channel on delivery).  The emulated amplifiers' TxPDOs come this way."""
        sched = self.scheduler
        with sched.lock:
            t = sched.time() + delay_s
            if at is not None:
                t = max(at, sched.now)
            q = self._queues.get(transmitter)
            if q is None:
                q = self._queues[transmitter] = []
                self._fifo_q[transmitter] = self._fifo.get(transmitter, False)
            if replace_pending:
                aid = msg.arbitration_id
                for p in q:
                    if p.aid == aid:
                        p.msg = msg
                        self.stats.replaced += 1
                        return True
            q.append(_Pending(t, next(self._seq), msg, transmitter))
            if not self._arbitration_scheduled:
                self._arbitration_scheduled = True
                sched.call_at(t if t > self._busy_until else self._busy_until,
                              self._arbitrate)
            return False

    def _schedule_arbitration(self, t: float) -> None:
        if not self._arbitration_scheduled:
            self._arbitration_scheduled = True
            self.scheduler.call_at(t, self._arbitrate)

    def _head(self, transmitter: str, now: float) -> _Pending | None:
        best = None
        if self._fifo_q.get(transmitter, False):
            for p in self._queues[transmitter]:  # kept in submission order
                if p.t_submit <= now:
                    return p
            return None
        for p in self._queues[transmitter]:
            if p.t_submit <= now and (best is None or p.aid < best.aid):
                best = p
        return best

    def _arbitrate(self) -> None:
        self._arbitration_scheduled = False
        now = self.scheduler.now
        if now < self._busy_until:
            self._schedule_arbitration(self._busy_until)
            return
        # Every transmitter presents its head (FIFO: its oldest due frame; priority
        # mailboxes: its lowest due identifier); the lowest identifier wins.
        best_id = 0x800
        winners: list[_Pending] = []
        fifo_q = self._fifo_q
        for name, q in self._queues.items():
            if not q:
                continue
            head = None
            if fifo_q[name]:
                for p in q:  # kept in submission order
                    if p.t_submit <= now:
                        head = p
                        break
            else:
                hid = 0x800
                for p in q:
                    if p.aid < hid and p.t_submit <= now:
                        head = p
                        hid = p.aid
            if head is None:
                continue
            if head.aid < best_id:
                best_id = head.aid
                winners = [head]
            elif head.aid == best_id:
                winners.append(head)
        if not winners:
            later = [p.t_submit for q in self._queues.values() for p in q]
            if later:
                self._schedule_arbitration(min(later))
            return
        for w in winners:
            self._queues[w.transmitter].remove(w)
        if len(winners) > 1 and \
                len({(bytes(w.msg.data), w.msg.is_remote_frame) for w in winners}) > 1:
            # Two senders of one identifier with different data: bit error, error frame.
            self.stats.collisions += 1
            bits = min(frame_bits(w.msg.arbitration_id, bytes(w.msg.data),
                                  w.msg.is_remote_frame) for w in winners)
            self._busy_until = now + bits / self.bitrate_bps
            err = can.Message(is_error_frame=True, arbitration_id=best_id,
                              timestamp=self._busy_until, channel=self.name)
            self.scheduler.call_at(self._busy_until, lambda: self._deliver(err, None))
        else:
            w = winners[0]
            msg = w.msg
            data = bytes(msg.data)
            bits = frame_bits(best_id, data, msg.is_remote_frame)
            t_end = now + (bits - IFS_BITS) / self.bitrate_bps
            self._busy_until = now + bits / self.bitrate_bps
            stats = self.stats
            stats.frames += 1
            stats.busy_s += bits / self.bitrate_bps
            stats.per_id[best_id] = stats.per_id.get(best_id, 0) + 1
            if self.trace is not None:
                self.trace.append(TraceRecord(now, t_end, w.transmitter, best_id, data,
                                              msg.is_remote_frame))
            msg.timestamp = t_end  # the submitted message is ours now (submit() copies)
            msg.channel = self.name
            self.scheduler.call_at(t_end, lambda: self._deliver(msg, w.transmitter))
        self._schedule_arbitration(self._busy_until)

    def _deliver(self, msg: can.Message, transmitter: str | None) -> None:
        receivers = self._receivers.get(transmitter)
        if receivers is None:  # (re)built after every attach / detach
            receivers = self._receivers[transmitter] = tuple(
                (ep, transmitter is not None and ep.owns(transmitter))
                for ep in self._endpoints)
        for ep, own in receivers:
            ep._deliver(msg, own)

    @property
    def utilisation(self) -> float:
        return self.stats.busy_s / max(self.scheduler.now, 1e-12)


class SimCanEndpoint(can.BusABC):
    """A python-can bus attached to a :class:`SimulatedCanBus`.

    ``transmitter_of(msg)`` names the CAN controller that sends ``msg`` (default: this
    endpoint); an endpoint shared by several emulated nodes passes one that returns the
    node, so that each node arbitrates with its own queue.  ``fifo``: this endpoint's own
    transmitter sends in submission order (a USB-CAN adapter), otherwise by priority.
    """

    def __init__(self, bus: SimulatedCanBus, name: str = "host", fifo: bool = True,
                 transmitter_of: Callable[[can.Message], str] | None = None,
                 receive_own_messages: bool = False, queue_messages: bool = True,
                 **kwargs):
        super().__init__(channel=bus.name, **kwargs)
        self.sim = bus
        self.name = name
        self.channel_info = f"simulated CAN {bus.name} ({name})"
        self._transmitter_of = transmitter_of
        self._receive_own = receive_own_messages
        self._queue_messages = queue_messages
        self._rx: queue.SimpleQueue[can.Message] = queue.SimpleQueue()
        self._listeners: list[Callable[[can.Message], None]] = []
        self._tx_listeners: list[Callable[[can.Message], None]] = []
        self.bus_off = False
        self.send_delay_s = 0.0
        bus.set_fifo(name, fifo)
        bus.attach(self)

    # ---- python-can API ----------------------------------------------------------------
    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._is_shutdown:
            raise can.CanOperationError(f"{self.channel_info} is shut down")
        if self.bus_off:
            raise can.CanOperationError(f"{self.channel_info}: controller is bus-off")
        name = self.name if self._transmitter_of is None else \
            f"{self.name}/{self._transmitter_of(msg)}"
        self.sim.submit(msg, name, delay_s=self.send_delay_s)

    def send_as(self, msg: can.Message, sub: str | None = None, replace: bool = False,
                at: float | None = None) -> bool:
        """Queue ``msg`` as controller ``sub`` of this endpoint (None: the endpoint itself),
        optionally as a mailbox update and with the sender's clock ``at``."""
        if self.bus_off or self._is_shutdown:
            raise can.CanOperationError(f"{self.channel_info} cannot send")
        name = self.name if sub is None else f"{self.name}/{sub}"
        return self.sim.submit(msg, name, replace_pending=replace, at=at)

    def submit_replacing(self, msg: can.Message, delay_s: float = 0.0) -> bool:
        """Queue ``msg``, overwriting a pending frame with the same id (mailbox update)."""
        if self.bus_off or self._is_shutdown:
            return False
        name = self.name if self._transmitter_of is None else \
            f"{self.name}/{self._transmitter_of(msg)}"
        return self.sim.submit(msg, name, delay_s=delay_s, replace_pending=True)

    def mailbox_sender(self, sub: str) -> Callable[[can.Message, float], bool]:
        """:meth:`submit_replacing` as controller ``sub`` of this endpoint, without the
        copy of the message: for an emulated node that hands over a fresh standard frame
        per call (its TxPDOs) and never touches it again."""
        name = f"{self.name}/{sub}"
        submit = self.sim.submit_owned

        def send(msg: can.Message, delay_s: float = 0.0) -> bool:
            if self.bus_off or self._is_shutdown:
                return False
            return submit(msg, name, delay_s, True)
        return send

    def _recv_internal(self, timeout: float | None):
        try:
            return self._rx.get(timeout=timeout) if timeout != 0 else \
                self._rx.get_nowait(), False
        except queue.Empty:
            return None, False

    def shutdown(self) -> None:
        self.sim.detach(self)
        super().shutdown()

    @property
    def state(self) -> can.BusState:
        return can.BusState.ERROR if self.bus_off else can.BusState.ACTIVE

    @state.setter
    def state(self, new_state: can.BusState) -> None:
        raise NotImplementedError("the simulated bus state cannot be set")

    # ---- simulation API ----------------------------------------------------------------
    def owns(self, transmitter: str) -> bool:
        return transmitter == self.name or transmitter.startswith(self.name + "/")

    def add_listener(self, fn: Callable[[can.Message], None]) -> None:
        """Call ``fn(msg)`` for every received frame, synchronously in bus time."""
        self._listeners.append(fn)

    def add_tx_listener(self, fn: Callable[[can.Message], None]) -> None:
        """Call ``fn(msg)`` when one of this endpoint's frames has been transmitted."""
        self._tx_listeners.append(fn)

    def _deliver(self, msg: can.Message, own: bool) -> None:
        if own:
            for fn in self._tx_listeners:
                fn(msg)
            if not self._receive_own:
                return
        for fn in self._listeners:
            fn(msg)
        if self._queue_messages:
            self._rx.put(msg)

    def time(self) -> float:
        """The bus's clock (model time)."""
        return self.sim.scheduler.time()


class SimulatedCanSystem:
    """The five buses of AAU-BOT1 on one scheduler."""

    def __init__(self, buses: tuple[int, ...], realtime: bool = False, trace: bool = False,
                 bitrate_bps: int = BITRATE_BPS):
        self.scheduler = CanScheduler(realtime=realtime)
        self.buses = {b: SimulatedCanBus(self.scheduler, f"can{b}", bitrate_bps, trace)
                      for b in buses}

    def start(self) -> SimulatedCanSystem:
        self.scheduler.start()
        return self

    def stop(self) -> None:
        self.scheduler.stop()


__all__ = ["BusStats", "CanScheduler", "SimCanEndpoint", "SimulatedCanBus",
           "SimulatedCanSystem", "TraceRecord"]
