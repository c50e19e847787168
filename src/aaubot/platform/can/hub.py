"""Loopback CAN for multi-process runs: a bus hub on 127.0.0.1 TCP (no kernel vcan here).

The hub process owns the five bit-timed buses (:mod:`~aaubot.platform.can.simbus`, real
time): every frame a client sends is queued at the time the client stamped it, arbitrates
by identifier against everything else on that bus, occupies the bus for its exact bits, and
is delivered to every other client of the bus with its end-of-frame time.  The hub can also
host the 23 emulated EPOS amplifiers itself (``--emulate``): they then answer in exact bus
time, as the real amplifiers would, and the driver process sees them only through TCP - like
the seed's on-board computer saw them through its USB-CAN adapters.

Clients use :class:`HubCanBus`, a python-can :class:`can.BusABC`; the clock shared by all
processes is ``time.monotonic()`` (CLOCK_MONOTONIC, system-wide on Linux).

Access: only the platform's own processes may use the buses.  The hub draws a random
16-byte token when it starts and hands it to its parent over a private pipe (the first
line it prints); the parent passes it to its children in the environment variable
``AAUBOT_CAN_HUB_TOKEN`` (never on a command line, which any local user can read in
``/proc``).  A client's first 24 bytes must be ``AUTH_MAGIC`` + the token; a connection
that does not start so is closed before it can send or receive a single frame (issue 13:
20 injected NMT stop frames halted five amplifiers).

Wire format, both directions: fixed 24-byte records ``<BBBBHHd8s``: type, bus, flags, dlc,
CAN id, sub-transmitter, time (s, monotonic), data.  Types: 1 hello (client: bus, flags bit
0 = FIFO transmitter, data = name), 2 frame, 3 transmitted (to the sender), 4 error frame,
5 hello acknowledged.  Flags on frames: 1 remote, 2 mailbox update (replace a pending frame
with the same id).
"""

from __future__ import annotations

import argparse
import hmac
import logging
import os
import queue
import secrets
import socket
import struct
import sys
import threading
import time
from collections import deque
from collections.abc import Callable

import can

from aaubot.platform.can.simbus import RECENT_SAMPLES, SimCanEndpoint, SimulatedCanSystem

log = logging.getLogger(__name__)

RECORD = struct.Struct("<BBBBHHd8s")
HELLO, FRAME, TX_DONE, ERROR_FRAME, HELLO_ACK = 1, 2, 3, 4, 5
FLAG_REMOTE, FLAG_REPLACE = 1, 2
FLAG_FIFO = 1
TOKEN_ENV = "AAUBOT_CAN_HUB_TOKEN"
AUTH_MAGIC = b"AAUBOTH1"  # + 16 token bytes = one 24-byte record
AUTH_TIMEOUT_S = 5.0
"""How long a new connection may take to present its token."""
SHUTDOWN_DRAIN_S = 0.5
"""How long a closing client waits for its queued frames to be transmitted."""


def _pack(kind: int, bus: int, msg: can.Message | None, flags: int = 0, sub: int = 0,
          t: float = 0.0, data: bytes = b"") -> bytes:
    if msg is not None:
        data = bytes(msg.data)
        if msg.is_remote_frame:
            flags |= FLAG_REMOTE
        return RECORD.pack(kind, bus, flags, len(data), msg.arbitration_id, sub, t, data)
    return RECORD.pack(kind, bus, flags, len(data), 0, sub, t, data)


def _read_exact(sock: socket.socket, n: int) -> bytes | None:
    buf = bytearray()
    while len(buf) < n:
        chunk = sock.recv(n - len(buf))
        if not chunk:
            return None
        buf += chunk
    return bytes(buf)


def _records(sock: socket.socket):
    """The records arriving on ``sock``, unpacked, until it closes: read in chunks of up
    to 64 kB (one recv per burst, not one per 24-byte record)."""
    buf = b""
    size = RECORD.size
    while True:
        chunk = sock.recv(65536)
        if not chunk:
            return
        buf += chunk
        whole = len(buf) - len(buf) % size
        if whole:
            yield from RECORD.iter_unpack(buf[:whole])
            buf = buf[whole:]


class _Writer:
    """Batches records to one socket from any thread (a slow client never blocks a bus)."""

    def __init__(self, sock: socket.socket):
        self.sock = sock
        self._q: queue.SimpleQueue[bytes | None] = queue.SimpleQueue()
        self.alive = True
        self._t = threading.Thread(target=self._run, daemon=True, name="can-hub-writer")
        self._t.start()

    def put(self, record: bytes) -> None:
        if self.alive:
            self._q.put(record)

    def close(self) -> None:
        self._q.put(None)

    def _run(self) -> None:
        while True:
            item = self._q.get()
            if item is None:
                return
            chunks = [item]
            try:
                while len(chunks) < 512:
                    more = self._q.get_nowait()
                    if more is None:
                        self._flush(chunks)
                        return
                    chunks.append(more)
            except queue.Empty:
                pass
            if not self._flush(chunks):
                return

    def _flush(self, chunks: list[bytes]) -> bool:
        try:
            self.sock.sendall(b"".join(chunks))
            return True
        except OSError:
            self.alive = False
            return False


class CanHub:
    """The hub: simulated buses in real time plus a TCP server for clients."""

    def __init__(self, buses: tuple[int, ...] = (1, 2, 3, 4, 5), port: int = 0,
                 host: str = "127.0.0.1", token: bytes | None = None):
        if host not in ("127.0.0.1", "localhost"):
            raise ValueError("the CAN hub listens on 127.0.0.1 only")
        self.token = token if token is not None else secrets.token_bytes(16)
        if len(self.token) != 16:
            raise ValueError("the hub token is 16 bytes")
        self.rejected = 0  # connections closed for a missing or wrong token
        self.system = SimulatedCanSystem(buses, realtime=True)
        self.server = socket.create_server((host, port))
        self.port = self.server.getsockname()[1]
        self._clients = 0
        self._threads: list[threading.Thread] = []
        self._running = False
        self._endpoints: list[SimCanEndpoint] = []

    def start(self) -> CanHub:
        self.system.start()
        self._running = True
        t = threading.Thread(target=self._accept, daemon=True, name="can-hub-accept")
        t.start()
        self._threads.append(t)
        return self

    def _accept(self) -> None:
        while self._running:
            try:
                sock, _ = self.server.accept()
            except OSError:
                return
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            t = threading.Thread(target=self._serve, args=(sock,), daemon=True,
                                 name="can-hub-client")
            t.start()
            self._threads.append(t)

    @property
    def token_hex(self) -> str:
        return self.token.hex()

    def _authenticated(self, sock: socket.socket) -> bool:
        try:
            sock.settimeout(AUTH_TIMEOUT_S)
            auth = _read_exact(sock, RECORD.size)
            sock.settimeout(None)
        except OSError:
            auth = None
        ok = auth is not None and hmac.compare_digest(auth, AUTH_MAGIC + self.token)
        if not ok:
            self.rejected += 1
            log.warning("CAN hub: a connection without the platform's token was closed")
        return ok

    def _serve(self, sock: socket.socket) -> None:
        if not self._authenticated(sock):
            sock.close()
            return
        hello = _read_exact(sock, RECORD.size)
        if hello is None:
            sock.close()
            return
        kind, bus_no, flags, _, _, _, _, name_raw = RECORD.unpack(hello)
        sim = self.system.buses.get(bus_no)
        if kind != HELLO or sim is None:
            sock.close()
            return
        self._clients += 1
        name = f"{name_raw.rstrip(bytes(1)).decode('ascii', 'replace') or 'client'}" \
               f"#{self._clients}"
        writer = _Writer(sock)
        ep = SimCanEndpoint(sim, name, fifo=bool(flags & FLAG_FIFO), queue_messages=False)
        self._endpoints.append(ep)

        def deliver(msg: can.Message) -> None:
            kind_out = ERROR_FRAME if msg.is_error_frame else FRAME
            writer.put(_pack(kind_out, bus_no, msg, t=msg.timestamp))

        def transmitted(msg: can.Message) -> None:
            writer.put(_pack(TX_DONE, bus_no, msg, t=msg.timestamp))

        ep.add_listener(deliver)
        ep.add_tx_listener(transmitted)
        writer.put(_pack(HELLO_ACK, bus_no, None, t=time.monotonic()))
        try:
            for kind, _, fl, dlc, cid, sub, t, data in _records(sock):
                if not self._running:
                    break
                if kind != FRAME or dlc > 8 or cid > 0x7FF:
                    continue  # a malformed record from a client is dropped
                msg = can.Message(arbitration_id=cid, data=data[:dlc], is_extended_id=False,
                                  is_remote_frame=bool(fl & FLAG_REMOTE))
                try:
                    ep.send_as(msg, None if sub == 0 else f"n{sub}", bool(fl & FLAG_REPLACE),
                               at=t)
                except (can.CanError, ValueError):
                    continue
        except OSError:
            pass
        finally:
            ep.shutdown()
            writer.close()
            try:
                sock.close()
            except OSError:
                pass

    def host_emulators(self, plan, sync_response_delay_s: float = 0.0,
                       backend_factory=None) -> dict:
        """Put the emulated EPOS amplifiers of ``plan`` on the hub's buses (exact time)."""
        from aaubot.platform.can.epos_emulator import (
            EmulatedBusNodes,
            EposEmulator,
            node_transmitter,
        )
        from aaubot.platform.can.selftest import simple_backends

        factory = backend_factory or simple_backends
        groups = {}
        for b, sim in self.system.buses.items():
            ep = SimCanEndpoint(sim, "epos", fifo=False, transmitter_of=node_transmitter,
                                queue_messages=False)
            self._endpoints.append(ep)
            emus = [EposEmulator(m.node_id, factory(m), sync_response_delay_s)
                    for m in plan.motors_on_bus(b)]
            groups[b] = EmulatedBusNodes(ep, emus)
        return groups

    def close(self) -> None:
        self._running = False
        try:
            self.server.close()
        except OSError:
            pass
        self.system.stop()
        for ep in self._endpoints:
            ep.shutdown()


class HubCanBus(can.BusABC):
    """A python-can bus on one bus of a :class:`CanHub` (another process, 127.0.0.1).

    ``channel`` is ``"<port>/<bus>"`` (e.g. ``"40123/2"``).  Besides ``recv()`` it offers the
    synchronous listeners the driver and emulators use (called in the reader thread).  A
    message whose ``timestamp`` lies in the future (``time.monotonic()``) is queued on the
    bus at that time."""

    def __init__(self, channel: str, name: str = "client", fifo: bool = True,
                 receive_own_messages: bool = False, queue_messages: bool = True,
                 connect_timeout_s: float = 5.0,
                 sub_of: Callable[[can.Message], int] | None = None,
                 token: bytes | str | None = None, **kwargs):
        try:
            port_text, bus_text = str(channel).split("/")
            port, bus_no = int(port_text), int(bus_text)
        except ValueError:
            raise can.CanInitializationError(
                f"hub channel must be '<port>/<bus>', got {channel!r}") from None
        super().__init__(channel=channel, **kwargs)
        self.channel = channel
        self.bus_no = bus_no
        self.channel_info = f"CAN hub 127.0.0.1:{port} bus {bus_no} ({name})"
        try:
            self.sock = socket.create_connection(("127.0.0.1", port), timeout=connect_timeout_s)
        except OSError as exc:
            raise can.CanInitializationError(f"{self.channel_info}: {exc}") from exc
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock.settimeout(None)
        if token is None:
            token = os.environ.get(TOKEN_ENV, "")
        if isinstance(token, str):
            try:
                token = bytes.fromhex(token)
            except ValueError:
                token = b""
        if len(token) != 16:
            self.sock.close()
            raise can.CanInitializationError(
                f"{self.channel_info}: no hub token (set {TOKEN_ENV} to the hub's token)")
        self.sock.sendall(AUTH_MAGIC + token)
        self._send_lock = threading.Lock()
        self._rx: queue.SimpleQueue[can.Message] = queue.SimpleQueue()
        self._queue_messages = queue_messages
        self._receive_own = receive_own_messages
        self._listeners: list[Callable[[can.Message], None]] = []
        self._tx_listeners: list[Callable[[can.Message], None]] = []
        self._ready = threading.Event()
        self._sub_of = sub_of  # several controllers behind one client (emulated nodes)
        self.bus_off = False
        self.connected = True
        self.latency_samples_s: deque[float] = deque(maxlen=RECENT_SAMPLES)  # the last ones
        self._sent = 0  # frames handed to the hub, and their transmissions confirmed
        self._transmitted = 0
        self._replacing = False  # mailbox updates may never be transmitted: no count
        self._tx_cond = threading.Condition()
        self.sock.sendall(RECORD.pack(HELLO, bus_no, FLAG_FIFO if fifo else 0, 0, 0, 0,
                                      time.monotonic(), name.encode()[:8].ljust(8, b"\0")))
        self._reader = threading.Thread(target=self._read_loop, daemon=True,
                                        name=f"can-hub-{bus_no}")
        self._reader.start()
        if not self._ready.wait(connect_timeout_s):
            raise can.CanInitializationError(f"{self.channel_info}: hub did not answer")

    def _read_loop(self) -> None:
        try:
            for kind, _, flags, dlc, cid, _, t, data in _records(self.sock):
                if kind == HELLO_ACK:
                    self._ready.set()
                    continue
                msg = can.Message(arbitration_id=cid, data=data[:dlc], is_extended_id=False,
                                  is_remote_frame=bool(flags & FLAG_REMOTE), timestamp=t,
                                  is_error_frame=kind == ERROR_FRAME, channel=self.channel)
                if kind == TX_DONE:
                    with self._tx_cond:
                        self._transmitted += 1
                        self._tx_cond.notify_all()
                    self._call(self._tx_listeners, msg)
                    if not self._receive_own:
                        continue
                self.latency_samples_s.append(time.monotonic() - t)
                self._call(self._listeners, msg)
                if self._queue_messages:
                    self._rx.put(msg)
        except OSError:
            pass
        self.connected = False
        with self._tx_cond:
            self._tx_cond.notify_all()

    def _call(self, listeners: list[Callable[[can.Message], None]], msg: can.Message) -> None:
        for fn in listeners:
            try:
                fn(msg)
            except Exception:  # a listener's bug must not stop the reader
                log.exception("CAN hub listener failed on frame %03X", msg.arbitration_id)

    # ---- python-can API ----------------------------------------------------------------
    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._send(msg, 0, 0 if self._sub_of is None else self._sub_of(msg))

    def _send(self, msg: can.Message, flags: int, sub: int) -> None:
        if self.bus_off:
            raise can.CanOperationError(f"{self.channel_info}: controller is bus-off")
        if not self.connected or self._is_shutdown:
            raise can.CanOperationError(f"{self.channel_info}: hub connection lost")
        if msg.is_extended_id or msg.arbitration_id > 0x7FF or len(msg.data) > 8:
            raise can.CanOperationError("the hub carries CAN 2.0A frames only")
        # A message stamped in the future (monotonic clock) is queued at that time.
        rec = _pack(FRAME, self.bus_no, msg, flags, sub, max(time.monotonic(), msg.timestamp))
        try:
            with self._send_lock:
                self.sock.sendall(rec)
                if flags & FLAG_REPLACE:
                    self._replacing = True
                else:
                    with self._tx_cond:
                        self._sent += 1
        except OSError as exc:
            self.connected = False
            raise can.CanOperationError(f"{self.channel_info}: {exc}") from exc

    def submit_replacing(self, msg: can.Message, delay_s: float = 0.0) -> bool:
        """Mailbox update as controller ``node`` of this client (the node-ID bits)."""
        try:
            self._send(msg, FLAG_REPLACE, (msg.arbitration_id & 0x7F) or 0x80)
        except can.CanError:
            return False
        return False  # the hub counts replacements; the client cannot know

    def _recv_internal(self, timeout: float | None):
        try:
            if timeout == 0:
                return self._rx.get_nowait(), False
            return self._rx.get(timeout=timeout), False
        except queue.Empty:
            return None, False

    def wait_transmitted(self, timeout_s: float) -> bool:
        """Block until every frame this client sent has been on the wire (the hub's
        transmit confirmations), at most ``timeout_s``; False on timeout or a lost hub.
        Not for a client that sent mailbox updates (a replaced frame is never sent)."""
        deadline = time.monotonic() + timeout_s
        with self._tx_cond:
            while self._transmitted < self._sent and self.connected:
                left = deadline - time.monotonic()
                if left <= 0 or self._replacing:
                    return False
                self._tx_cond.wait(left)
            return self._transmitted >= self._sent

    def shutdown(self) -> None:
        """Close the connection once the frames already sent are on the wire (at most
        ``SHUTDOWN_DRAIN_S``): the hub drops a departed client's queued frames, and the
        last frames are often the ones that matter -- the closing control word that
        switches the amplifiers off."""
        if self.connected and not self._is_shutdown:
            self.wait_transmitted(SHUTDOWN_DRAIN_S)
        try:
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self.sock.close()
        super().shutdown()

    # ---- the synchronous-listener API of the simulated endpoints -----------------------
    def add_listener(self, fn: Callable[[can.Message], None]) -> None:
        self._listeners.append(fn)

    def add_tx_listener(self, fn: Callable[[can.Message], None]) -> None:
        self._tx_listeners.append(fn)

    def time(self) -> float:
        return time.monotonic()


def main(argv: list[str] | None = None) -> int:
    """``python -m aaubot.platform.can.hub``: run a hub; prints ``port <n>`` when ready."""
    ap = argparse.ArgumentParser(prog="aaubot-can-hub", description=__doc__.split("\n\n")[0])
    ap.add_argument("--port", type=int, default=0, help="TCP port on 127.0.0.1 (0: any)")
    ap.add_argument("--buses", default="1,2,3,4,5", help="bus numbers (Table K.1)")
    ap.add_argument("--emulate", action="store_true", help="host the 23 emulated amplifiers")
    ap.add_argument("--plan", default="seed", help="PDO plan (for the emulated amplifiers)")
    ap.add_argument("--seconds", type=float, default=0.0,
                    help="stop after this long (0: until stdin closes)")
    args = ap.parse_args(argv)
    buses = tuple(int(b) for b in args.buses.split(","))
    hub = CanHub(buses, args.port).start()
    if args.emulate:
        from aaubot.platform.can.plan import PdoPlan

        hub.host_emulators(PdoPlan.preset(args.plan))
    print(f"port {hub.port} token {hub.token_hex}", flush=True)  # to the parent's pipe
    try:
        if args.seconds > 0:
            time.sleep(args.seconds)
        else:
            sys.stdin.read()  # the parent closes our stdin to stop us
    except KeyboardInterrupt:
        pass
    finally:
        hub.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["CanHub", "HubCanBus", "RECORD"]
