"""The EPOS 70/10 object dictionary (maxon EDS) and the CANopen/EPOS constants we use.

Objects, modes and codes from the EPOS firmware specification (maxon, April 2010;
``shared/reference/epos``) and ``PROTOCOLS.md``.  The maxon EDS ships with the package
(``platform/can/data/maxon-70_10.eds``: ``shared/reference/epos``'s file with object 0x201B
given ``DataType=0x000F``, ``AccessType=rw``, so that ``canopen.import_od`` loads it as it
is; maxon's original lies beside it as ``maxon-70_10.original.eds``); a file given by
``AAUBOT_EPOS_EDS`` gets those two keys filled in before import if it lacks them, and the
motor current limits 0x6410.1/.2 get the EPOS 70/10's range (deviation C2).
"""

from __future__ import annotations

import configparser
import copy
import io
import os
from enum import IntEnum, IntFlag
from functools import cache
from pathlib import Path

import canopen

EDS_ENV = "AAUBOT_EPOS_EDS"
DEFAULT_EDS_PATH = Path(__file__).resolve().parent / "data" / "maxon-70_10.eds"


def eds_path() -> Path:
    """Where the maxon EDS is read from (environment ``AAUBOT_EPOS_EDS`` overrides)."""
    return Path(os.environ.get(EDS_ENV, DEFAULT_EDS_PATH))


@cache
def _patched_eds_text(path: str) -> str:
    parser = configparser.RawConfigParser(inline_comment_prefixes=(";",))
    parser.optionxform = str  # keep key case
    try:
        with open(path, encoding="latin-1") as fh:
            parser.read_file(fh)
    except OSError as exc:
        from aaubot.errors import ConfigError

        raise ConfigError(f"cannot read the EPOS EDS {path}: {exc} (set {EDS_ENV})") from exc
    for section in parser.sections():
        if parser.has_option(section, "ObjectType") and \
                int(parser.get(section, "ObjectType"), 0) == 2:  # DOMAIN
            if not parser.has_option(section, "DataType"):
                parser.set(section, "DataType", "0x000F")
            if not parser.has_option(section, "AccessType"):
                parser.set(section, "AccessType", "rw")
    # The EDS caps the motor current limits at 1000 / 2000 mA, below the EPOS 70/10's
    # 10 A continuous / 25 A peak rating; lift them (deviation C2).
    for section, high in (("6410sub1", "10000"), ("6410sub2", "25000")):
        if parser.has_section(section):
            parser.set(section, "HighLimit", high)
    out = io.StringIO()
    parser.write(out)
    return out.getvalue()


@cache
def _base_object_dictionary(path: str) -> canopen.ObjectDictionary:
    stream = io.StringIO(_patched_eds_text(path))
    stream.name = "maxon-70_10.eds"  # canopen picks the parser by suffix
    return canopen.import_od(stream, 1)


def load_object_dictionary(node_id: int, path: Path | None = None) -> canopen.ObjectDictionary:
    """The ``canopen`` object dictionary of one EPOS 70/10 with ``$NODEID`` resolved.

    The EDS is imported once (``canopen.import_od``); each node ID gets a copy of its
    objects and variables (:func:`_copy_object_dictionary`: per-variable shallow copies,
    the read-only metadata such as value descriptions shared) whose node-relative defaults
    (``$NODEID+...``, flagged ``relative`` by canopen) are re-evaluated.  The result is
    cached and shared (driver and emulator of a node use the same one): treat it as
    read-only - node state lives in the nodes, not here."""
    return _object_dictionary(node_id, str(path or eds_path()))


@cache
def _object_dictionary(node_id: int, path: str) -> canopen.ObjectDictionary:
    if not 1 <= node_id <= 127:
        raise ValueError(f"CANopen node ID must be 1..127, got {node_id}")
    od = _copy_object_dictionary(_base_object_dictionary(path))
    od.node_id = node_id
    for obj in od.values():
        variables = [obj] if isinstance(obj, canopen.objectdictionary.ODVariable) \
            else list(obj.values())
        for var in variables:
            if getattr(var, "relative", False) and var.default_raw:
                var.default = _node_relative(var.default_raw, node_id)
    return od


def _copy_object_dictionary(base: canopen.ObjectDictionary) -> canopen.ObjectDictionary:
    """A copy of ``base`` whose objects and variables are new objects (each variable's
    attributes copied; its metadata dicts, never written, shared): what ``copy.deepcopy``
    gives for the parts a node can change, at a fraction of its cost (23 nodes: about a
    second of start-up with deepcopy on this machine)."""
    od = canopen.ObjectDictionary()
    od.comments = base.comments
    od.bitrate = base.bitrate
    od.node_id = base.node_id
    od.device_information = base.device_information
    for obj in base.values():
        if isinstance(obj, canopen.objectdictionary.ODVariable):
            od.add_object(copy.copy(obj))
            continue
        container = copy.copy(obj)
        container.subindices = {}
        container.names = {}
        for var in obj.values():
            container.add_member(copy.copy(var))
        od.add_object(container)
    return od


def _node_relative(expr: str, node_id: int) -> int:
    """Evaluate an EDS value such as ``$NODEID+0x40000180`` for ``node_id``."""
    total = 0
    for term in expr.replace(" ", "").upper().split("+"):
        total += node_id if term == "$NODEID" else int(term, 0)
    return total


class Obj(IntEnum):
    """Object indices used by the driver and the emulator (firmware spec ch. 14)."""

    DEVICE_TYPE = 0x1000
    ERROR_REGISTER = 0x1001
    COB_ID_SYNC = 0x1005
    GUARD_TIME = 0x100C  # U16, ms (life guarding; unused: heartbeat instead, 14.6)
    LIFE_TIME_FACTOR = 0x100D  # U8 (life guarding; unused, 14.7)
    COB_ID_EMCY = 0x1014
    CONSUMER_HEARTBEAT = 0x1016  # sub 1, 2: U32 = producer node ID << 16 | time ms (14.11)
    PRODUCER_HEARTBEAT = 0x1017
    RXPDO1_COMM = 0x1400
    RXPDO1_MAP = 0x1600
    TXPDO1_COMM = 0x1800
    TXPDO1_MAP = 0x1A00
    CURRENT_MODE_SETTING = 0x2030  # I16, mA
    POSITION_MODE_SETTING = 0x2062  # I32, qc
    VELOCITY_MODE_SETTING = 0x206B  # I32, rpm
    ANALOG_INPUTS = 0x207C  # sub 1, 2: I16, mV
    HOMING_CURRENT_THRESHOLD = 0x2080  # U16, mA; homing modes only (filler, C3)
    HOME_POSITION = 0x2081  # I32, qc; homing modes only (filler, C3)
    FOLLOWING_ERROR_ACTUAL = 0x20F4  # I16, qc
    CONTROLWORD = 0x6040
    STATUSWORD = 0x6041
    MODES_OF_OPERATION = 0x6060
    MODES_OF_OPERATION_DISPLAY = 0x6061
    POSITION_DEMAND = 0x6062
    POSITION_ACTUAL = 0x6064  # I32, qc
    MAX_FOLLOWING_ERROR = 0x6065  # U32, qc (default 2000, the seed's "2000 ticks", 7.5)
    VELOCITY_ACTUAL = 0x606C  # I32, rpm
    CURRENT_ACTUAL = 0x6078  # I16, mA
    TARGET_POSITION = 0x607A  # I32, qc
    SOFTWARE_POSITION_LIMIT = 0x607D  # sub 1 min, sub 2 max, I32 qc
    MAX_PROFILE_VELOCITY = 0x607F  # U32, rpm
    PROFILE_VELOCITY = 0x6081  # U32, rpm
    PROFILE_ACCELERATION = 0x6083  # U32, rpm/s
    PROFILE_DECELERATION = 0x6084  # U32, rpm/s
    QUICKSTOP_DECELERATION = 0x6085
    HOMING_METHOD = 0x6098  # I8; homing mode only (1-byte filler, P1)
    VELOCITY_CONTROL_PARAMETER = 0x60F9  # sub 1 P, 2 I (I16; units: P3)
    POSITION_CONTROL_PARAMETER = 0x60FB  # sub 1 P, 2 I, 3 D, 4 Kw, 5 Ka
    TARGET_VELOCITY = 0x60FF
    MOTOR_DATA = 0x6410  # sub 1 continuous current limit mA, sub 2 output current limit mA


class NmtCommand(IntEnum):
    """NMT command specifiers (COB-ID 0x000; firmware spec 11.3)."""

    START = 0x01
    STOP = 0x02
    PRE_OPERATIONAL = 0x80
    RESET_NODE = 0x81
    RESET_COMMUNICATION = 0x82


class NmtState(IntEnum):
    """NMT states as carried in heartbeat/boot-up messages."""

    INITIALISING = 0x00
    STOPPED = 0x04
    OPERATIONAL = 0x05
    PRE_OPERATIONAL = 0x7F


class Controlword(IntEnum):
    """Device control commands, low byte of the controlword (firmware spec Table 3)."""

    DISABLE_VOLTAGE = 0x0000
    QUICK_STOP = 0x0002
    SHUTDOWN = 0x0006
    SWITCH_ON = 0x0007
    ENABLE_OPERATION = 0x000F
    FAULT_RESET = 0x0080
    # Profile position mode (Table 6): enable + new set-point (bit 4) + change immediately (5)
    PP_NEW_SETPOINT = 0x003F
    PP_SETPOINT_CLEARED = 0x002F


class Statusword(IntFlag):
    """Statusword bits (firmware spec Table 1, Table 8)."""

    READY_TO_SWITCH_ON = 1 << 0
    SWITCHED_ON = 1 << 1
    OPERATION_ENABLED = 1 << 2
    FAULT = 1 << 3
    VOLTAGE_ENABLED = 1 << 4
    QUICK_STOP = 1 << 5
    SWITCH_ON_DISABLED = 1 << 6
    WARNING = 1 << 7
    OFFSET_CURRENT_MEASURED = 1 << 8
    REMOTE = 1 << 9
    TARGET_REACHED = 1 << 10
    INTERNAL_LIMIT = 1 << 11
    SETPOINT_ACK = 1 << 12
    FOLLOWING_ERROR = 1 << 13
    REFRESH = 1 << 14


class DriveState(IntEnum):
    """States of the EPOS device state machine (firmware spec 8.1).  Values are the
    statusword pattern of bits 0-6 (with bit 8 'offset current measured' set)."""

    NOT_READY_TO_SWITCH_ON = 0x0100
    SWITCH_ON_DISABLED = 0x0140
    READY_TO_SWITCH_ON = 0x0121
    SWITCHED_ON = 0x0123
    OPERATION_ENABLED = 0x0137
    QUICK_STOP_ACTIVE = 0x0117
    FAULT_REACTION_ACTIVE = 0x011F
    FAULT = 0x0108

    @classmethod
    def from_statusword(cls, sw: int) -> DriveState:
        """Decode the state from a statusword, masking bits 0-3, 5, 6 (firmware Table 1)."""
        low = sw & 0x6F
        table = {0x00: cls.NOT_READY_TO_SWITCH_ON, 0x40: cls.SWITCH_ON_DISABLED,
                 0x21: cls.READY_TO_SWITCH_ON, 0x23: cls.SWITCHED_ON,
                 0x27: cls.OPERATION_ENABLED, 0x07: cls.QUICK_STOP_ACTIVE,
                 0x0F: cls.FAULT_REACTION_ACTIVE, 0x2F: cls.FAULT_REACTION_ACTIVE,
                 0x08: cls.FAULT, 0x28: cls.FAULT}
        try:
            return table[low]
        except KeyError:
            raise ValueError(f"statusword {sw:#06x} is no EPOS state") from None


class EmcyCode(IntEnum):
    """EPOS emergency error codes (firmware spec Table 37; the ones we emit or handle)."""

    NO_ERROR = 0x0000
    GENERIC = 0x1000
    OVER_CURRENT = 0x2310
    CAN_OVERRUN_OBJECTS_LOST = 0x8110
    CAN_OVERRUN = 0x8111
    CAN_PASSIVE = 0x8120
    CAN_LIFE_GUARD = 0x8130
    CAN_COB_ID_COLLISION = 0x8150
    CAN_BUS_OFF = 0x81FD
    CAN_RX_QUEUE_OVERRUN = 0x81FE
    CAN_TX_QUEUE_OVERRUN = 0x81FF
    CAN_PDO_LENGTH = 0x8210
    FOLLOWING_ERROR = 0x8611
    SOFTWARE_POSITION_LIMIT = 0xFF09

    @classmethod
    def describe(cls, code: int) -> str:
        try:
            return cls(code).name.lower()
        except ValueError:
            return f"error code {code:#06x}"


ERROR_REGISTER_OF = {
    EmcyCode.GENERIC: 0x01, EmcyCode.OVER_CURRENT: 0x02, EmcyCode.FOLLOWING_ERROR: 0x20,
    EmcyCode.CAN_PDO_LENGTH: 0x10, EmcyCode.CAN_BUS_OFF: 0x10, EmcyCode.CAN_OVERRUN: 0x10,
    EmcyCode.CAN_OVERRUN_OBJECTS_LOST: 0x10, EmcyCode.CAN_TX_QUEUE_OVERRUN: 0x10,
    EmcyCode.CAN_RX_QUEUE_OVERRUN: 0x10, EmcyCode.SOFTWARE_POSITION_LIMIT: 0x80,
}
"""Error register value sent with each code (firmware spec Table 37)."""

COB_NMT = 0x000
COB_SYNC = 0x080
COB_EMCY_BASE = 0x080  # + node ID
COB_TXPDO_BASE = (0x180, 0x280, 0x380, 0x480)  # + node ID, TxPDO1..4 defaults
COB_RXPDO_BASE = (0x200, 0x300, 0x400, 0x500)  # + node ID, RxPDO1..4 defaults
COB_SDO_TX = 0x580  # server -> client, + node ID
COB_SDO_RX = 0x600  # client -> server, + node ID
COB_HEARTBEAT = 0x700  # + node ID
MASTER_NODE_ID = 0x7F
"""The CANopen master's node ID: the CAN server produces its heartbeat on 0x700 + 0x7F =
0x77F (CiA 301 error control; no amplifier of Table K.1 has ID 0x7F)."""
PDO_COB_ID_INVALID = 1 << 31  # bit 31 of 0x14xx.1/0x18xx.1: PDO does not exist / disabled

ENCODER_PULSES_PER_TURN = 2048
"""Motor encoder pulses per turn (seed 3.3); counted in quadrature."""
QUADCOUNTS_PER_TURN = 4 * ENCODER_PULSES_PER_TURN
ANALOG_INPUT_MV_PER_LSB = 5000.0 / 1024.0
"""EPOS analog input: 10 bit over 0..5 V, 4.88 mV per step (firmware spec 10.1)."""
EPOS_SAMPLE_PERIOD_S = 0.001
"""Position regulator sample period T_s (seed eq. 7.21-7.23, Table 7.1)."""


__all__ = ["ANALOG_INPUT_MV_PER_LSB", "COB_HEARTBEAT", "COB_SYNC", "MASTER_NODE_ID",
           "Controlword", "DriveState", "EmcyCode", "NmtCommand", "NmtState", "Obj",
           "QUADCOUNTS_PER_TURN", "Statusword", "eds_path", "load_object_dictionary"]
