"""Pseudo-terminals standing in for the USB serial converters (seed 4.4, 4.7.1).

An emulator owns the master side; a driver opens the slave path with pyserial exactly
as it would open ``/dev/ttyUSB0``.  Closing the master is the emulated "unplug": the
slave side then reads EIO, which pyserial reports as ``SerialException``.
"""

from __future__ import annotations

import errno
import os
import select
import tty
from dataclasses import dataclass, field

__all__ = ["PseudoTerminal"]


@dataclass
class PseudoTerminal:
    """A raw pty pair.  ``slave_path`` is what a driver opens.

    The emulator keeps its own slave descriptor open so that the terminal does not hang
    up between driver sessions (a real converter stays plugged in while no program has
    it open)."""

    master_fd: int
    slave_fd: int
    slave_path: str
    closed: bool = field(default=False)

    @classmethod
    def open(cls) -> PseudoTerminal:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line editing, 8-bit clean
        os.set_blocking(master, False)
        return cls(master, slave, os.ttyname(slave))

    def write(self, data: bytes) -> int:
        """Write what the pty buffer takes now (non-blocking); returns bytes written."""
        if self.closed or not data:
            return 0
        try:
            return os.write(self.master_fd, data)
        except BlockingIOError:
            return 0
        except OSError as exc:
            if exc.errno in (errno.EIO, errno.EBADF):
                return 0
            raise

    def read(self, timeout_s: float) -> bytes:
        """Bytes the driver wrote, waiting at most ``timeout_s``; b"" if none."""
        if self.closed:
            return b""
        try:
            ready, _, _ = select.select([self.master_fd], [], [], max(0.0, timeout_s))
        except (OSError, ValueError):
            return b""
        if not ready:
            return b""
        try:
            return os.read(self.master_fd, 4096)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError as exc:
            if exc.errno in (errno.EIO, errno.EBADF):
                return b""
            raise

    def unread(self) -> int:
        """Bytes written to the driver that it has not read yet (the slave's input queue);
        0 when closed."""
        if self.closed:
            return 0
        import fcntl
        import struct
        import termios

        try:
            buf = fcntl.ioctl(self.slave_fd, termios.FIONREAD, b"\0\0\0\0")
        except OSError:
            return 0
        return struct.unpack("i", buf)[0]

    def close(self) -> None:
        """Unplug: close both descriptors; the driver's next read fails."""
        if self.closed:
            return
        self.closed = True
        for fd in (self.master_fd, self.slave_fd):
            try:
                os.close(fd)
            except OSError:
                pass


def unread_bytes(pty: PseudoTerminal | None, queued: bytes | bytearray) -> int:
    """Bytes an emulator emitted that its driver has not read yet: still ``queued`` in the
    emulator or in the pty's input queue; 0 when unplugged (no pty, or closed)."""
    if pty is None or pty.closed:
        return 0
    return len(queued) + pty.unread()
