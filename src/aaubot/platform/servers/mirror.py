"""Read-only mirror of the shared memory over TCP (seed 4.3: "an exact copy of the shared
memory" on an external computer).

The mirror maps the segment read-only (PROT_READ: it cannot write it) and never reads from
its clients beyond noticing that they left.  It listens on 127.0.0.1 unless told another
address.  Wire format (all integers little-endian), version :data:`MIRROR_VERSION`:

on connect, once::

    b"AAUBOTMR"  u32 mirror version  u32 n  n bytes of UTF-8 JSON = the segment layout
    (magic, layout version, hash, sizes, every block's offset / record size / count /
    numpy dtype description: ``Segment.describe()``)

then every ``1 / rate`` s::

    b"FRAM"  u64 frame number  i64 CLOCK_MONOTONIC ns (server)  u32 n  n bytes = the
    segment image: header, then every record as [u64 seq][payload], each record a
    consistent (sequence-locked) copy; decode with the layout's offsets and dtypes.

A slow client gets the newest image when it is ready (frames are skipped, never queued).
:class:`MirrorClient` is the Python end; it rebuilds the controllers'
:class:`~aaubot.robotio.interface.SensorSnapshot` from an image.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import socket
import struct
import sys
import threading
import time

import numpy as np

from aaubot.errors import AaubotError, ProtocolError
from aaubot.platform.shm.layout import (
    BLOCKS,
    LAYOUT_VERSION,
    OFFSETS,
    SERVER_DTYPE,
    Segment,
    ServerRole,
    ServerState,
    layout_hash,
)
from aaubot.platform.shm.seqlock import SEQ_BYTES

__all__ = ["MIRROR_VERSION", "MirrorServer", "MirrorClient", "MirrorImage", "main"]

log = logging.getLogger(__name__)
HELLO_MAGIC = b"AAUBOTMR"
FRAME_MAGIC = b"FRAM"
MIRROR_VERSION = 1
_FRAME_HEAD = struct.Struct("<4sQqI")


class MirrorServer:
    """Serve ``segment`` (attached read-only) to TCP clients at ``rate_hz``."""

    def __init__(self, segment: Segment, host: str = "127.0.0.1", port: int = 0,
                 rate_hz: float = 50.0):
        if not segment.readonly:
            raise AaubotError("the mirror serves a read-only attachment only")
        if not rate_hz > 0:
            raise AaubotError(f"mirror rate must be > 0 Hz, got {rate_hz}")
        self.segment = segment
        self.rate_hz = rate_hz
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._sock.bind((host, port))
        except OSError as exc:
            self._sock.close()
            raise AaubotError(f"mirror cannot listen on {host}:{port}: {exc}") from None
        self._sock.listen(4)
        self._sock.settimeout(0.2)
        self.address = self._sock.getsockname()
        self._hello = self._make_hello()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.clients = 0
        self.frames_sent = 0

    def _make_hello(self) -> bytes:
        doc = json.dumps(self.segment.describe()).encode()
        return HELLO_MAGIC + struct.pack("<II", MIRROR_VERSION, len(doc)) + doc

    def serve_forever(self) -> None:
        while not self._stop.is_set():
            try:
                conn, addr = self._sock.accept()
            except TimeoutError:
                continue
            except OSError:
                break
            t = threading.Thread(target=self._client, args=(conn, addr), daemon=True,
                                 name=f"mirror-{addr[1]}")
            t.start()
            self._threads.append(t)

    def _client(self, conn: socket.socket, addr) -> None:
        self.clients += 1
        frame = 0
        try:
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            conn.sendall(self._hello)
            period = 1.0 / self.rate_hz
            next_t = time.monotonic()
            while not self._stop.is_set():
                image = self.segment.image()
                frame += 1
                conn.sendall(_FRAME_HEAD.pack(FRAME_MAGIC, frame, time.monotonic_ns(),
                                              len(image)) + image)
                self.frames_sent += 1
                next_t += period
                delay = next_t - time.monotonic()
                if delay > 0:
                    self._stop.wait(delay)
                else:
                    next_t = time.monotonic()
        except OSError:
            pass  # client left
        finally:
            self.clients -= 1
            conn.close()

    def start_thread(self) -> threading.Thread:
        t = threading.Thread(target=self.serve_forever, daemon=True, name="mirror-accept")
        t.start()
        return t

    def stop(self) -> None:
        self._stop.set()
        self._sock.close()


def _recv_exact(sock: socket.socket, n: int) -> bytes:
    buf = bytearray()
    while len(buf) < n:
        chunk = sock.recv(n - len(buf))
        if not chunk:
            raise ConnectionError("mirror closed the connection")
        buf += chunk
    return bytes(buf)


class MirrorImage:
    """One received segment image, decoded with the layout the server announced (which
    must equal this code's: same version and hash)."""

    def __init__(self, frame: int, stamp_ns: int, data: bytes):
        self.frame = frame
        self.stamp_ns = stamp_ns
        self.data = data
        self._blocks = {b.name: b for b in BLOCKS}

    def read(self, block: str, index: int = 0) -> np.void:
        b = self._blocks[block]
        offset = OFFSETS[block] + index * b.record_size + SEQ_BYTES
        return np.frombuffer(self.data, b.dtype, count=1, offset=offset)[0].copy()

    def snapshot(self):
        from aaubot.platform.robotio import snapshot_from_records

        return snapshot_from_records(self.read("flags"), self.read("cycle"), self.read("epos"),
                                     self.read("fts"), self.read("imu"))


class MirrorClient:
    """Connect to a mirror; :meth:`receive` returns the next :class:`MirrorImage`."""

    def __init__(self, host: str, port: int, timeout_s: float = 5.0):
        try:
            self.sock = socket.create_connection((host, port), timeout=timeout_s)
        except OSError as exc:
            raise AaubotError(f"cannot connect to the mirror at {host}:{port}: {exc}") \
                from None
        head = _recv_exact(self.sock, 16)
        magic, (version, n) = head[:8], struct.unpack("<II", head[8:])
        if magic != HELLO_MAGIC:
            raise ProtocolError("not an AAU-BOT1 mirror", head)
        if version != MIRROR_VERSION:
            raise ProtocolError(f"mirror protocol version {version}, this client reads "
                                f"{MIRROR_VERSION}")
        self.layout = json.loads(_recv_exact(self.sock, n))
        if self.layout["version"] != LAYOUT_VERSION or \
                self.layout["layout_hash"] != f"{layout_hash():016x}":
            raise ProtocolError(f"mirror serves layout {self.layout['version']} "
                                f"({self.layout['layout_hash']}), this code reads "
                                f"{LAYOUT_VERSION} ({layout_hash():016x})")

    def receive(self) -> MirrorImage:
        head = _recv_exact(self.sock, _FRAME_HEAD.size)
        magic, frame, stamp, n = _FRAME_HEAD.unpack(head)
        if magic != FRAME_MAGIC:
            raise ProtocolError("bad mirror frame", head)
        return MirrorImage(frame, stamp, _recv_exact(self.sock, n))

    def close(self) -> None:
        self.sock.close()


def main(argv: list[str] | None = None) -> int:
    """``python -m aaubot.platform.servers.mirror --shm NAME [--host H] [--port P]``;
    prints the bound address as one JSON line."""
    p = argparse.ArgumentParser(prog="aaubot-mirror")
    p.add_argument("--shm", required=True)
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1: this computer only)")
    p.add_argument("--port", type=int, default=0, help="TCP port (default: any free)")
    p.add_argument("--rate-hz", type=float, default=50.0)
    args = p.parse_args(argv)
    try:
        seg = Segment.attach(args.shm, readonly=True)
        server = MirrorServer(seg, args.host, args.port, args.rate_hz)
    except AaubotError as exc:
        print(f"mirror: error: {exc}", file=sys.stderr, flush=True)
        return 2
    print(json.dumps({"host": server.address[0], "port": server.address[1]}), flush=True)
    # the status record is written through a separate writable attachment (the mirror's
    # own record only; the data it serves comes from the read-only mapping)
    status = Segment.attach(args.shm)
    from aaubot.platform.servers.signals import on_stop_signals

    on_stop_signals(server.stop)
    t = server.start_thread()
    while t.is_alive():
        rec = np.zeros(1, SERVER_DTYPE)[0]
        rec["pid"] = os.getpid()
        rec["heartbeat_ns"] = time.monotonic_ns()
        rec["loops"] = server.frames_sent
        rec["rate_hz"] = server.rate_hz
        rec["state"] = int(ServerState.RUNNING)
        rec["message"] = f"{server.address[0]}:{server.address[1]}, {server.clients} " \
                         f"client(s)".encode()
        status.write("servers", rec, ServerRole.MIRROR)
        t.join(0.1)
    rec["state"] = int(ServerState.STOPPED)
    status.write("servers", rec, ServerRole.MIRROR)
    return 0


if __name__ == "__main__":
    sys.exit(main())
