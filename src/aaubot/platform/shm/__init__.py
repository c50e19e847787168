"""The platform's shared memory: versioned layout, sequence locks, command ring (seed 4.3)."""

from aaubot.platform.shm.layout import (
    BLOCKS,
    LAYOUT_VERSION,
    DeviceHealth,
    DeviceKind,
    Measurement,
    Segment,
    ServerRole,
    ServerState,
    ShmLayoutError,
)
from aaubot.platform.shm.ring import CommandRingReader, CommandRingWriter
from aaubot.platform.shm.seqlock import SeqlockRecord, TornReadError

__all__ = ["BLOCKS", "LAYOUT_VERSION", "CommandRingReader", "CommandRingWriter", "DeviceHealth",
           "DeviceKind", "Measurement", "Segment", "SeqlockRecord", "ServerRole", "ServerState",
           "ShmLayoutError", "TornReadError"]
