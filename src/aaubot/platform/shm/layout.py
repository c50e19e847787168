"""The platform's shared-memory segment: a versioned binary layout (seed 4.3).

One file in ``/dev/shm`` (``aaubot-<name>``), mapped by every platform process.  All
numbers little-endian; every record 8-byte aligned and guarded by its own sequence lock
(:mod:`~aaubot.platform.shm.seqlock`); every record has exactly one writing process.

Header (offset 0, :data:`HEADER_DTYPE`, 1024 bytes reserved)::

    magic        8 s   b"AAUBOTSM"
    version      u32   LAYOUT_VERSION (incompatible change -> +1)
    header_size  u32   1024
    segment_size u64   bytes of the whole file
    layout_hash  u64   first 8 bytes of SHA-256 over the block table and dtypes
    period_ns    u64   control period (seed: 4 ms, 250 Hz)
    created_ns   i64   CLOCK_MONOTONIC at creation
    creator_pid  i64
    n_blocks     u32
    table        n_blocks x (name 16 s, offset u64, record_size u64, count u64)

A block is ``count`` records of ``[seq u64][payload]``; the payloads' numpy dtypes are
the ``*_DTYPE`` constants below (documented in ``docs/platform.md``).  A reader checks
magic, version and hash before it trusts anything (:meth:`Segment.attach`).
"""

from __future__ import annotations

import hashlib
import mmap
import os
import time
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path

import numpy as np

from aaubot.errors import AaubotError, ConfigError
from aaubot.platform.shm.seqlock import SEQ_BYTES, SeqlockRecord, check_cpu
from aaubot.robot.wiring import N_CAN_BUSES, N_MOTORS

__all__ = [
    "MAGIC", "LAYOUT_VERSION", "HEADER_SIZE", "SHM_DIR", "RING_SLOTS", "N_FTS_AMPLIFIERS",
    "Measurement", "ServerRole", "ServerState", "DeviceHealth", "DeviceKind", "DEVICE_SLOTS",
    "BLOCKS", "BlockSpec", "HOMING_DTYPE", "HOMING_REASON_BYTES", "HomingSource",
    "Segment", "ShmLayoutError", "device_slot", "layout_hash",
    "CYCLE_DTYPE", "EPOS_DTYPE", "FTS_DTYPE", "IMU_DTYPE", "FLAGS_DTYPE", "COMMAND_DTYPE",
    "RING_HEAD_DTYPE", "ACTUATOR_DTYPE", "SERVER_DTYPE", "DEVICE_DTYPE",
    "MESSAGE_BYTES", "ESTOP_REQUEST_DTYPE", "ESTOP_STATE_DTYPE",
    "ESTOP_SOURCES", "ESTOP_SOURCE_NAMES", "ESTOP_REASON_BYTES", "SAFE_STATE_REASONS",
]

MAGIC = b"AAUBOTSM"
LAYOUT_VERSION = 5
HEADER_SIZE = 1024
SHM_DIR = Path("/dev/shm")
RING_SLOTS = 16
"""Command ring buffer length (seed 4.5: preallocated ring buffer)."""
N_FTS_AMPLIFIERS = 6  # seed Table 4.1: three per foot
MESSAGE_BYTES = 160


class ShmLayoutError(AaubotError):
    """A segment that is missing, not ours, or of another layout version."""


class Measurement(IntEnum):
    """The seven switchable outputs of the seed's sensor block (4.2, Fig. 4.3): the four
    EPOS measurements (current i, relative angle theta_rel, absolute angle theta_abs,
    velocity omega), the two FTS and the IMU.  Index into ``flags.enable``."""

    ENCODER = 0  # theta_rel, 0x6064
    VELOCITY = 1  # omega, 0x606C
    CURRENT = 2  # i, 0x6078
    POTENTIOMETER = 3  # theta_abs, analog input 0x207C
    FTS_RIGHT = 4
    FTS_LEFT = 5
    IMU = 6


class ServerRole(IntEnum):
    """Index of each platform process's status record."""

    SUPERVISOR = 0
    CAN = 1  # sensor server 1 + actuator server (one EPOS driver, deviation M3)
    RS485 = 2  # sensor server 2: the six Lorenz FTS amplifiers
    IMU = 3  # sensor server 3: the Xsens MTi (the seed's unfinished part)
    MIRROR = 4
    CONTROLLER = 5


class HomingSource(IntEnum):
    """Where the encoder references came from."""

    NONE = 0  # not homed (yet, or refused: see the record's reason)
    POTENTIOMETERS = 1  # start-up homing from the potentiometers (the robot's way)
    IDEAL = 2  # --encoders-homed: the position counters taken as the joint angles


class ServerState(IntEnum):
    ABSENT = 0
    STARTING = 1
    RUNNING = 2
    FAULT = 3  # running, in its safe state
    STOPPED = 4


class DeviceHealth(IntEnum):
    """Watchdog state of one device."""

    UNKNOWN = 0  # not started / not used
    OK = 1
    SILENT = 2  # no sample within the watchdog time
    FAILED = 3  # silent past the give-up time (seed: 5 s)
    DISCONNECTED = 4  # port or bus gone
    DISABLED = 5  # switched off by the enable flags


class DeviceKind(IntEnum):
    EPOS = 0
    FTS = 1
    IMU = 2


DEVICE_SLOTS: tuple[tuple[DeviceKind, int], ...] = (
    tuple((DeviceKind.EPOS, k) for k in range(N_MOTORS))
    + tuple((DeviceKind.FTS, k) for k in range(N_FTS_AMPLIFIERS))
    + ((DeviceKind.IMU, 0),))
"""Device health records: 23 EPOS (motor index order, Table K.1), 6 FTS amplifiers (seed
Table 4.1 order), 1 IMU."""


def device_slot(kind: DeviceKind, index: int) -> int:
    return DEVICE_SLOTS.index((kind, index))


# ---- payload dtypes (little-endian, aligned) -------------------------------------------
CYCLE_DTYPE = np.dtype([
    ("cycle", "<u8"),  # driver cycles since start (one SYNC each)
    ("stamp_ns", "<i8"),  # CLOCK_MONOTONIC when the cycle's readings were complete
    ("time_s", "<f8"),  # cycle * period: the drivers' time (= the virtual robot's in lockstep)
    ("period_s", "<f8"),
    ("lockstep", "u1"),  # 1: the CAN server waits for the controller's command each cycle
    ("safe_state", "u1"),  # 1: amplifiers disabled by a fault
    ("mode", "i1"),  # AmplifierMode of the PDO plan
    ("fault", "u1"),  # why the safe state: SAFE_STATE_REASONS index (0: none)
    ("_pad", "u1", (4,)),
], align=True)
SAFE_STATE_REASONS = ("", "emcy", "following_error", "sdo_timeout", "sdo_abort", "bus_off",
                      "device_silent", "enable_failed", "emergency_stop",
                      "encoder_potentiometer")
"""``cycle.fault``: the driver's first fault reason (``epos_driver.FaultReason`` values)."""

EPOS_MOTOR_DTYPE = np.dtype([
    ("sequence", "<u8"),  # cycles with a fresh sample
    ("stamp_ns", "<i8"),  # CLOCK_MONOTONIC of the cycle that delivered it
    ("position_qc", "<i4"),  # 0x6064
    ("velocity_rpm", "<i4"),  # 0x606C
    ("current_ma", "<i4"),  # 0x6078
    ("pot_mv", "<i4"),  # 0x207C.1
    ("position_rad", "<f8"),  # joint side, from this motor's encoder
    ("velocity_rad_s", "<f8"),  # joint side
    ("current_a", "<f8"),  # motor current
    ("absolute_rad", "<f8"),  # joint potentiometer
    ("fresh", "u1"),  # this cycle's TxPDOs all arrived
    ("fault", "u1"),  # EMCY seen
    ("_pad", "u1", (6,)),
], align=True)
EPOS_DTYPE = np.dtype([("cycle", "<u8"), ("stamp_ns", "<i8"),
                       ("motor", EPOS_MOTOR_DTYPE, (N_MOTORS,))], align=True)

FTS_AMP_DTYPE = np.dtype([
    ("sequence", "<u8"),  # frames received
    ("stamp_ns", "<i8"),
    ("shear_counts", "<i4"),  # channel A
    ("bending_counts", "<i4"),  # channel B
    ("sw_id", "u1"), ("counter", "u1"), ("_pad", "u1", (6,)),
], align=True)
FTS_FOOT_DTYPE = np.dtype([
    ("sequence", "<u8"), ("stamp_ns", "<i8"),
    ("wrench", "<f8", (6,)),  # Fx Fy Fz (N) Mx My Mz (N m), FTS frame (eq. 3.4/3.7)
    ("valid", "u1"), ("_pad", "u1", (7,)),
], align=True)
FTS_DTYPE = np.dtype([("amplifier", FTS_AMP_DTYPE, (N_FTS_AMPLIFIERS,)),
                      ("foot", FTS_FOOT_DTYPE, (2,))], align=True)  # foot 0 right, 1 left

IMU_DTYPE = np.dtype([
    ("sequence", "<u8"), ("stamp_ns", "<i8"),
    ("orientation_wxyz", "<f8", (4,)), ("rate_of_turn_rad_s", "<f8", (3,)),
    ("acceleration_m_s2", "<f8", (3,)),
    ("packet_counter", "<u4"), ("valid", "u1"), ("_pad", "u1", (3,)),
], align=True)

FLAGS_DTYPE = np.dtype([
    ("enable", "u1", (8,)),  # Measurement index -> 1 on / 0 off (seed 4.2); [7] spare
    ("mode", "i1"),  # the platform's command mode (PDO plan, Tables J.1-J.3)
    ("lockstep", "u1"),
    ("_pad", "u1", (6,)),
], align=True)

COMMAND_DTYPE = np.dtype([
    ("number", "<u8"),  # 1, 2, ... per command written
    ("for_cycle", "<u8"),  # the sensor cycle the controller computed it from
    ("stamp_ns", "<i8"),
    ("mode", "i1", (N_MOTORS,)),  # AmplifierMode per motor
    ("_pad", "u1", (1,)),
    ("position_rad", "<f8", (N_MOTORS,)),  # joint side
    ("velocity_rad_s", "<f8", (N_MOTORS,)),  # joint side
    ("current_a", "<f8", (N_MOTORS,)),  # motor
], align=True)
RING_HEAD_DTYPE = np.dtype([("head", "<u8"), ("controller_pid", "<i8"),
                            ("heartbeat_ns", "<i8")], align=True)
ACTUATOR_DTYPE = np.dtype([
    ("tail", "<u8"),  # commands consumed
    ("applied_number", "<u8"),  # number of the command last sent
    ("applied_cycle", "<u8"),  # the driver cycle it was sent in
    ("skipped", "<u8"),  # commands overtaken by a newer one before a cycle took them
    ("rejected", "<u8"),  # commands refused (mode not the plan's, non-finite)
    ("frames", "<u8", (N_CAN_BUSES,)),  # command frames sent per bus (1..5)
], align=True)

SERVER_DTYPE = np.dtype([
    ("pid", "<i8"), ("heartbeat_ns", "<i8"), ("loops", "<u8"), ("rate_hz", "<f8"),
    ("state", "u1"), ("_pad", "u1", (7,)),
    ("message", f"S{MESSAGE_BYTES}"),  # last report (watchdog, fault), UTF-8
], align=True)

DEVICE_DTYPE = np.dtype([
    ("samples", "<u8"), ("lost", "<u8"), ("last_ns", "<i8"), ("rate_hz", "<f8"),
    ("health", "u1"), ("_pad", "u1", (7,)),
], align=True)

ESTOP_SOURCES = 2
ESTOP_SOURCE_NAMES = ("supervisor", "controller")
"""Emergency-stop request records: 0 the platform supervisor (`platform up --estop-at`,
:meth:`Platform.emergency_stop`), 1 the controller (:meth:`ShmRobotIO.emergency_stop`, the
control supervisor's layer 3); one writer each."""
ESTOP_REASON_BYTES = 128
ESTOP_REQUEST_DTYPE = np.dtype([
    ("request", "<u8"),  # incremented per request (the CAN server acts on a change)
    ("stamp_ns", "<i8"),  # CLOCK_MONOTONIC of the request
    ("reason", f"S{ESTOP_REASON_BYTES}"),
], align=True)
ESTOP_STATE_DTYPE = np.dtype([
    ("cycle", "<u8"),  # the CAN server's cycle when the quick stop went out
    ("sync", "<u8"),  # SYNCs sent by then (a stand-in's quick_stop_sync is comparable)
    ("stamp_ns", "<i8"),
    ("latched", "u1"), ("_pad", "u1", (7,)),
    ("reason", f"S{ESTOP_REASON_BYTES}"),
], align=True)

HOMING_REASON_BYTES = 256
HOMING_DTYPE = np.dtype([
    ("stamp_ns", "<i8"),  # CLOCK_MONOTONIC when the homing finished
    ("homed", "u1"),  # 1: every actuated joint's encoders referenced to its potentiometer
    ("source", "u1"),  # HomingSource
    ("_pad", "u1", (6,)),
    ("joint_rad", "<f8", (19,)),  # homed joint angle (seed order; NaN: toes, not homed)
    ("sigma_steps", "<f8", (19,)),  # robust spread of the readings (ADC steps)
    ("samples", "<i4", (19,)),  # readings averaged (outliers dropped)
    ("rejected", "<i4", (19,)),  # outliers dropped
    ("reason", f"S{HOMING_REASON_BYTES}"),  # why not homed (names the joint)
], align=True)
"""Start-up homing (:mod:`aaubot.platform.homing`), written once by the CAN server."""


@dataclass(frozen=True)
class BlockSpec:
    """``count`` sequence-locked records of one payload dtype; ``writer`` is the one
    process that writes them."""

    name: str
    dtype: np.dtype
    count: int
    writer: str

    @property
    def record_size(self) -> int:
        size = SEQ_BYTES + self.dtype.itemsize
        return (size + 7) // 8 * 8


BLOCKS: tuple[BlockSpec, ...] = (
    BlockSpec("flags", FLAGS_DTYPE, 1, "supervisor (at creation)"),
    BlockSpec("cycle", CYCLE_DTYPE, 1, "CAN server"),
    BlockSpec("epos", EPOS_DTYPE, 1, "CAN server (sensor server 1)"),
    BlockSpec("fts", FTS_DTYPE, 1, "RS485 server (sensor server 2)"),
    BlockSpec("imu", IMU_DTYPE, 1, "IMU server"),
    BlockSpec("ring_head", RING_HEAD_DTYPE, 1, "controller"),
    BlockSpec("commands", COMMAND_DTYPE, RING_SLOTS, "controller"),
    BlockSpec("actuator", ACTUATOR_DTYPE, 1, "CAN server (actuator server)"),
    BlockSpec("servers", SERVER_DTYPE, len(ServerRole), "each process its own record"),
    BlockSpec("devices", DEVICE_DTYPE, len(DEVICE_SLOTS), "the server of the device"),
    BlockSpec("estop_request", ESTOP_REQUEST_DTYPE, ESTOP_SOURCES,
              "supervisor (0), controller (1)"),
    BlockSpec("estop_state", ESTOP_STATE_DTYPE, 1, "CAN server"),
    BlockSpec("homing", HOMING_DTYPE, 1, "CAN server (start-up homing)"),
)

_TABLE_ENTRY = np.dtype([("name", "S16"), ("offset", "<u8"), ("record_size", "<u8"),
                         ("count", "<u8")])
HEADER_DTYPE = np.dtype([
    ("magic", "S8"), ("version", "<u4"), ("header_size", "<u4"), ("segment_size", "<u8"),
    ("layout_hash", "<u8"), ("period_ns", "<u8"), ("created_ns", "<i8"),
    ("creator_pid", "<i8"), ("n_blocks", "<u4"), ("_pad", "<u4"),
    ("table", _TABLE_ENTRY, (24,)),
])
assert HEADER_DTYPE.itemsize <= HEADER_SIZE


def _offsets() -> dict[str, int]:
    out, offset = {}, HEADER_SIZE
    for b in BLOCKS:
        out[b.name] = offset
        offset += b.record_size * b.count
        offset = (offset + 63) // 64 * 64
    out["_end"] = offset
    return out


OFFSETS = _offsets()
SEGMENT_SIZE = OFFSETS["_end"]


def layout_hash() -> int:
    """Hash of the block table and every dtype: a reader built from other code refuses."""
    h = hashlib.sha256()
    h.update(MAGIC + LAYOUT_VERSION.to_bytes(4, "little"))
    for b in BLOCKS:
        h.update(f"{b.name}:{OFFSETS[b.name]}:{b.record_size}:{b.count}:{b.dtype.descr}"
                 .encode())
    return int.from_bytes(h.digest()[:8], "little")


def segment_path(name: str) -> Path:
    if not name or "/" in name or name.startswith("."):
        raise ConfigError(f"shared-memory name {name!r} must be a plain file name")
    return SHM_DIR / f"aaubot-{name}"


class Segment:
    """A mapped platform segment.  :meth:`create` (supervisor) or :meth:`attach`
    (everybody else; ``readonly`` maps it PROT_READ, as the TCP mirror does)."""

    def __init__(self, path: Path, mm: mmap.mmap, readonly: bool, owner: bool):
        self.path = path
        self._mm = mm
        self.readonly = readonly
        self.owner = owner
        self.buffer = memoryview(mm)
        self._header = np.frombuffer(self.buffer, HEADER_DTYPE, count=1)
        self.header = self._header[0]
        self._records: dict[str, tuple[SeqlockRecord, ...]] = {}
        for b in BLOCKS:
            base = OFFSETS[b.name]
            self._records[b.name] = tuple(SeqlockRecord(self.buffer, base + k * b.record_size,
                                                        b.dtype) for k in range(b.count))

    # ---- life cycle --------------------------------------------------------------------
    @classmethod
    def create(cls, name: str, period_s: float = 0.004, replace: bool = False) -> Segment:
        """Create and initialise ``/dev/shm/aaubot-<name>`` (zeroed records)."""
        check_cpu()
        path = segment_path(name)
        if replace and path.exists():
            path.unlink()
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            raise ShmLayoutError(f"shared memory {path} exists already (another platform "
                                 "running? remove it or choose another name)") from None
        try:
            os.ftruncate(fd, SEGMENT_SIZE)
            mm = mmap.mmap(fd, SEGMENT_SIZE, mmap.MAP_SHARED, mmap.PROT_READ | mmap.PROT_WRITE)
        finally:
            os.close(fd)
        seg = cls(path, mm, readonly=False, owner=True)
        h = np.zeros(1, HEADER_DTYPE)[0]
        h["magic"] = MAGIC
        h["version"] = LAYOUT_VERSION
        h["header_size"] = HEADER_SIZE
        h["segment_size"] = SEGMENT_SIZE
        h["layout_hash"] = layout_hash()
        h["period_ns"] = int(round(period_s * 1e9))
        h["created_ns"] = time.monotonic_ns()
        h["creator_pid"] = os.getpid()
        h["n_blocks"] = len(BLOCKS)
        for k, b in enumerate(BLOCKS):
            h["table"][k] = (b.name.encode(), OFFSETS[b.name], b.record_size, b.count)
        # the magic goes last: a reader attaching meanwhile sees no valid header yet
        magic = h["magic"]
        h["magic"] = b""
        seg._header[0] = h
        seg._header["magic"][0] = magic
        return seg

    @classmethod
    def attach(cls, name: str, readonly: bool = False) -> Segment:
        check_cpu()
        path = segment_path(name)
        try:
            fd = os.open(path, os.O_RDONLY if readonly else os.O_RDWR)
        except FileNotFoundError:
            raise ShmLayoutError(f"no platform shared memory {path} (is `aaubot platform up` "
                                 "running?)") from None
        try:
            size = os.fstat(fd).st_size
            if size < HEADER_SIZE:
                raise ShmLayoutError(f"{path} is {size} bytes: not a platform segment")
            prot = mmap.PROT_READ if readonly else mmap.PROT_READ | mmap.PROT_WRITE
            mm = mmap.mmap(fd, size, mmap.MAP_SHARED, prot)
        finally:
            os.close(fd)
        h = np.frombuffer(mm, HEADER_DTYPE, count=1)[0]
        problem = None
        if bytes(h["magic"]) != MAGIC:
            problem = f"bad magic {bytes(h['magic'])!r}"
        elif int(h["version"]) != LAYOUT_VERSION:
            problem = f"layout version {int(h['version'])}, this code reads {LAYOUT_VERSION}"
        elif int(h["layout_hash"]) != layout_hash() or size != SEGMENT_SIZE:
            problem = "layout hash or size differs (built from other code)"
        if problem:
            del h
            mm.close()
            raise ShmLayoutError(f"{path}: {problem}")
        del h
        return cls(path, mm, readonly=readonly, owner=False)

    def close(self) -> None:
        self._records.clear()
        self.header = self._header = None
        self.buffer.release()
        try:
            self._mm.close()
        except BufferError:
            pass  # numpy views still alive somewhere; the mapping goes with the process
        if self.owner:
            self.unlink()

    def unlink(self) -> None:
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass

    def __enter__(self) -> Segment:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- access ------------------------------------------------------------------------
    @property
    def period_s(self) -> float:
        return int(self.header["period_ns"]) * 1e-9

    def record(self, block: str, index: int = 0) -> SeqlockRecord:
        try:
            return self._records[block][index]
        except KeyError:
            raise KeyError(f"no block {block!r}; blocks: {', '.join(self._records)}") from None

    def records(self, block: str) -> tuple[SeqlockRecord, ...]:
        return self._records[block]

    def read(self, block: str, index: int = 0) -> np.void:
        return self.record(block, index).read()[0]

    def write(self, block: str, value, index: int = 0) -> None:
        if self.readonly:
            raise ShmLayoutError("segment attached read-only")
        self.record(block, index).write(value)

    def image(self) -> bytes:
        """The whole segment with every record copied consistently (the TCP mirror's
        frame): header, then each record's counter and payload."""
        out = bytearray(self.buffer[:SEGMENT_SIZE])
        for b in BLOCKS:
            for rec in self._records[b.name]:
                value, seq = rec.read()
                out[rec.offset:rec.offset + SEQ_BYTES] = seq.to_bytes(8, "little")
                out[rec.offset + SEQ_BYTES:rec.offset + rec.size] = value.tobytes()
        return bytes(out)

    def describe(self) -> dict:
        """The layout as JSON (docs, the mirror's hello, `aaubot platform up --layout`)."""
        return {"magic": MAGIC.decode(), "version": LAYOUT_VERSION, "header_size": HEADER_SIZE,
                "segment_size": SEGMENT_SIZE, "layout_hash": f"{layout_hash():016x}",
                "period_s": self.period_s,
                "blocks": [{"name": b.name, "offset": OFFSETS[b.name],
                            "record_size": b.record_size, "count": b.count,
                            "writer": b.writer, "dtype": b.dtype.descr} for b in BLOCKS]}


def describe_layout() -> dict:
    """The layout without a segment (same as :meth:`Segment.describe` minus the period)."""
    return {"magic": MAGIC.decode(), "version": LAYOUT_VERSION, "header_size": HEADER_SIZE,
            "segment_size": SEGMENT_SIZE, "layout_hash": f"{layout_hash():016x}",
            "blocks": [{"name": b.name, "offset": OFFSETS[b.name], "record_size": b.record_size,
                        "count": b.count, "writer": b.writer, "dtype": b.dtype.descr}
                       for b in BLOCKS]}
