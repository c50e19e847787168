"""Wire format of the lockstep simulator interface (seed 4.8, Table 4.2), version 1.

Specified for other languages in ``docs/sim-protocol.md``; this module is the reference
implementation used by both the server and :class:`aaubot.sim.client.SimClient`.

A *frame* is a 4-byte unsigned big-endian length ``N`` followed by ``N`` bytes of UTF-8
JSON holding one object.  ``1 <= N <= MAX_FRAME_BYTES``.  Requests::

    {"v": 1, "id": <any JSON value>, "call": "<name>", "args": {...}}

Replies echo ``id``::

    {"v": 1, "id": ..., "ok": true, "result": {...}}
    {"v": 1, "id": ..., "ok": false, "error": {"code": "<ErrorCode>", "message": "..."}}
"""

from __future__ import annotations

import json
import socket
import struct
from enum import StrEnum
from typing import Any

from aaubot.errors import ProtocolError

PROTOCOL_VERSION = 1
MAX_FRAME_BYTES = 1 << 20  # 1 MiB
HEADER = struct.Struct(">I")
DEFAULT_PORT = 7450
DEFAULT_HOST = "127.0.0.1"


class ErrorCode(StrEnum):
    """The ``error.code`` values of a failed reply."""

    EMPTY_FRAME = "empty_frame"  # N = 0
    OVERSIZED = "oversized"  # N > MAX_FRAME_BYTES; the server then closes the connection
    MALFORMED_JSON = "malformed_json"  # not UTF-8 JSON
    BAD_REQUEST = "bad_request"  # JSON but not a request object (missing/wrong fields)
    VERSION_MISMATCH = "version_mismatch"  # "v" is not PROTOCOL_VERSION
    UNKNOWN_CALL = "unknown_call"
    BAD_ARGUMENT = "bad_argument"  # missing, extra, wrong shape or out-of-range argument
    SIMULATION_ERROR = "simulation_error"  # the simulation diverged (revert to go on)
    INTERNAL = "internal"


class RemoteError(ProtocolError):
    """An error reply from the server."""

    def __init__(self, code: str, message: str):
        self.code = code
        self.remote_message = message
        super().__init__(f"simulator replied {code}: {message}")


def encode_frame(obj: Any) -> bytes:
    """One frame: length header + compact JSON (NaN/inf are not allowed: use null)."""
    body = json.dumps(obj, separators=(",", ":"), allow_nan=False).encode("utf-8")
    if len(body) > MAX_FRAME_BYTES:
        raise ProtocolError(f"frame of {len(body)} bytes exceeds {MAX_FRAME_BYTES}")
    return HEADER.pack(len(body)) + body


def recv_exact(sock: socket.socket, n: int) -> bytes | None:
    """Read exactly n bytes; None if the peer closed the connection first."""
    chunks = []
    while n:
        chunk = sock.recv(min(n, 65536))
        if not chunk:
            return None
        chunks.append(chunk)
        n -= len(chunk)
    return b"".join(chunks)


def recv_frame_bytes(sock: socket.socket) -> tuple[int, bytes | None] | None:
    """(length, body) of the next frame; body is None when the length is 0 or oversized
    (not read); None when the peer closed (also mid-frame)."""
    head = recv_exact(sock, HEADER.size)
    if head is None:
        return None
    (n,) = HEADER.unpack(head)
    if n == 0 or n > MAX_FRAME_BYTES:
        return n, None
    body = recv_exact(sock, n)
    if body is None:
        return None
    return n, body


def decode_json(body: bytes) -> Any:
    try:
        return json.loads(body.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ProtocolError(f"not UTF-8 JSON: {exc}", body) from exc


def reply_ok(request_id: Any, result: dict) -> dict:
    return {"v": PROTOCOL_VERSION, "id": request_id, "ok": True, "result": result}


def reply_error(request_id: Any, code: ErrorCode, message: str) -> dict:
    return {"v": PROTOCOL_VERSION, "id": request_id, "ok": False,
            "error": {"code": code.value, "message": message}}


__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "MAX_FRAME_BYTES", "PROTOCOL_VERSION", "ErrorCode",
           "RemoteError", "decode_json", "encode_frame", "recv_exact", "recv_frame_bytes",
           "reply_error", "reply_ok"]
