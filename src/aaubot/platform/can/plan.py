"""The PDO plan: which frames cross each bus every cycle (seed App. J, Tables J.1-J.7, K.1).

One cycle on each of the five buses (seed 3.2.4, Fig. 4.9):

1. SYNC (COB-ID 0x080, 0 bytes, Table J.6) from the on-board computer;
2. every amplifier answers with its TxPDOs (Table J.7), all mapped for transmission type 1
   (synchronous, every SYNC):

   ===========  ======================================  ==========
   COB-ID       content                                 bytes
   ===========  ======================================  ==========
   0x180+node   velocity (rpm, I32), position (qc, I32)      8
   0x280+node   velocity (I32), current (mA, I16), pot (mV, I16)  8
   0x380+node   position (I32), current (I16), pot (I16)      8
   ===========  ======================================  ==========

3. the command RxPDOs of the families in use (Tables J.1 velocity 0x201-0x20A, J.2
   position 0x301-0x30A, J.3 current 0x401-0x405): one frame carries the set-points of up
   to two (four for current) joints, and both amplifiers of a dual-motor joint map the same
   bytes; a frame is sent when one of its joints has a motor in its family;
4. the control frame, COB-ID 0x501, heard by all amplifiers (Table J.4): the control word
   and one mode byte (0x6060) per amplifier of the bus, so modes are per motor (P1).

The seed's Table J.7 sends all three TxPDOs of every node on every SYNC (``seed`` plan);
every measurement is then carried twice.  The ``all`` plan keeps every measurement but
drops the redundant 0x380+node frame; ``position_velocity`` switches current and
potentiometer off (the seed's Simulink source block could switch each measurement off,
seed 4.2, Fig. 4.3).

Byte offsets inside a shared command frame: the EPOS has no dummy mapping
(``DummyUsage`` all 0 in the EDS), so an amplifier skips the bytes of the other amplifier
by mapping harmless objects first: 0x2081 home position (4 bytes) and 0x2080 homing current
threshold (2 bytes), used only in homing mode (deviation C3).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from enum import Enum
from functools import cached_property

from aaubot.platform.can.od import COB_SYNC, Obj
from aaubot.platform.can.timing import BITRATE_BPS, FrameBudget
from aaubot.robot.joints import Joint
from aaubot.robot.wiring import MOTORS_BY_INDEX, N_CAN_BUSES, MotorSlot, motors_of_joint
from aaubot.robotio.interface import AmplifierMode

BUSES: tuple[int, ...] = tuple(range(1, N_CAN_BUSES + 1))
"""CAN bus numbers 1..5 (seed Table K.1)."""

COB_CONTROLWORD = 0x501
"""Control word RxPDO heard by every amplifier (seed Table J.4)."""


class Measurement(Enum):
    """What an EPOS can report (seed 4.2: current, relative angle, absolute angle, velocity)."""

    VELOCITY = "velocity"  # 0x606C, I32, motor rpm
    POSITION = "position"  # 0x6064, I32, motor quadcounts (relative, encoder)
    CURRENT = "current"  # 0x6078, I16, motor mA
    ABSOLUTE = "absolute"  # 0x207C.1, I16, potentiometer voltage mV (10-bit ADC)

    @property
    def mapping(self) -> tuple[int, int, int]:
        """(index, subindex, bits) of the object carrying this measurement."""
        return _MEASUREMENT_OBJECT[self]


_MEASUREMENT_OBJECT = {
    Measurement.VELOCITY: (int(Obj.VELOCITY_ACTUAL), 0, 32),
    Measurement.POSITION: (int(Obj.POSITION_ACTUAL), 0, 32),
    Measurement.CURRENT: (int(Obj.CURRENT_ACTUAL), 0, 16),
    Measurement.ABSOLUTE: (int(Obj.ANALOG_INPUTS), 1, 16),
}


class TxPdo(Enum):
    """The three TxPDO layouts of seed Table J.7 (value: PDO number 1..3 = COB base / 0x100)."""

    TX1 = 1
    TX2 = 2
    TX3 = 3

    @property
    def cob_base(self) -> int:
        return 0x80 + 0x100 * self.value

    @property
    def fields(self) -> tuple[Measurement, ...]:
        return _TX_FIELDS[self]

    @property
    def dlc(self) -> int:
        return sum(m.mapping[2] for m in self.fields) // 8

    def cob_id(self, node_id: int) -> int:
        return self.cob_base + node_id


_TX_FIELDS = {
    TxPdo.TX1: (Measurement.VELOCITY, Measurement.POSITION),
    TxPdo.TX2: (Measurement.VELOCITY, Measurement.CURRENT, Measurement.ABSOLUTE),
    TxPdo.TX3: (Measurement.POSITION, Measurement.CURRENT, Measurement.ABSOLUTE),
}

# Tables J.1 (velocity, 4-byte set-points), J.2 (position, 4 bytes), J.3 (current, 2 bytes):
# (frame number, joints in byte order).  COB-ID = mode base + frame number.
_VELOCITY_POSITION_FRAMES: tuple[tuple[int, tuple[Joint, ...]], ...] = (
    (0x01, (Joint.RIGHT_ANKLE_ROLL, Joint.RIGHT_ANKLE_PITCH)),
    (0x02, (Joint.RIGHT_KNEE_PITCH,)),
    (0x03, (Joint.RIGHT_HIP_ROLL, Joint.RIGHT_HIP_PITCH)),
    (0x04, (Joint.RIGHT_HIP_YAW, Joint.RIGHT_SHOULDER_PITCH)),
    (0x05, (Joint.LEFT_HIP_YAW, Joint.LEFT_HIP_PITCH)),
    (0x06, (Joint.LEFT_HIP_ROLL, Joint.LEFT_SHOULDER_PITCH)),
    (0x07, (Joint.LEFT_KNEE_PITCH, Joint.LEFT_ANKLE_PITCH)),
    (0x08, (Joint.LEFT_ANKLE_ROLL,)),
    (0x09, (Joint.WAIST_YAW, Joint.WAIST_ROLL)),
    (0x0A, (Joint.WAIST_PITCH,)),
)
_CURRENT_FRAMES: tuple[tuple[int, tuple[Joint, ...]], ...] = (
    (0x01, (Joint.RIGHT_ANKLE_ROLL, Joint.RIGHT_ANKLE_PITCH, Joint.RIGHT_KNEE_PITCH)),
    (0x02, (Joint.RIGHT_HIP_ROLL, Joint.RIGHT_HIP_PITCH, Joint.RIGHT_HIP_YAW,
            Joint.RIGHT_SHOULDER_PITCH)),
    (0x03, (Joint.LEFT_HIP_YAW, Joint.LEFT_HIP_PITCH, Joint.LEFT_HIP_ROLL,
            Joint.LEFT_SHOULDER_PITCH)),
    (0x04, (Joint.LEFT_KNEE_PITCH, Joint.LEFT_ANKLE_PITCH, Joint.LEFT_ANKLE_ROLL)),
    (0x05, (Joint.WAIST_YAW, Joint.WAIST_ROLL, Joint.WAIST_PITCH)),
)

COMMAND_MODES = (AmplifierMode.POSITION, AmplifierMode.VELOCITY, AmplifierMode.CURRENT,
                 AmplifierMode.PROFILE_POSITION)
"""Modes the plan can command (Tables J.1-J.3); profile position reuses the J.2 frames."""

PLAN_MODES = (*COMMAND_MODES, AmplifierMode.DISABLED)
"""Per-motor modes a plan accepts; a single DISABLED motor among enabled ones runs in
current mode at 0 mA (the shared control word cannot switch one power stage off, P2)."""

FAMILIES = (AmplifierMode.VELOCITY, AmplifierMode.POSITION, AmplifierMode.CURRENT)
"""The three command-frame families in frame order: J.1 (0x201..), J.2 (0x301..),
J.3 (0x401..)."""

_FAMILY_FRAMES = {
    AmplifierMode.VELOCITY: (0x200, _VELOCITY_POSITION_FRAMES, 32),
    AmplifierMode.POSITION: (0x300, _VELOCITY_POSITION_FRAMES, 32),
    AmplifierMode.CURRENT: (0x400, _CURRENT_FRAMES, 16),
}
_FAMILY_RXPDO = {AmplifierMode.VELOCITY: 1, AmplifierMode.POSITION: 2,
                 AmplifierMode.CURRENT: 3}
"""RxPDO number of each family's set-point slot; RxPDO 4 = control word + mode (P1)."""
RXPDO_CONTROL = 4

_FILLERS = {  # bytes to skip -> harmless homing-only objects (C3, P1)
    0: (),
    1: ((int(Obj.HOMING_METHOD), 0, 8),),
    2: ((int(Obj.HOMING_CURRENT_THRESHOLD), 0, 16),),
    3: ((int(Obj.HOMING_CURRENT_THRESHOLD), 0, 16), (int(Obj.HOMING_METHOD), 0, 8)),
    4: ((int(Obj.HOME_POSITION), 0, 32),),
    6: ((int(Obj.HOME_POSITION), 0, 32), (int(Obj.HOMING_CURRENT_THRESHOLD), 0, 16)),
}


def family_of(mode: AmplifierMode) -> AmplifierMode:
    """The command-frame family that carries ``mode``'s set-point: profile position ->
    POSITION (J.2), DISABLED -> CURRENT (J.3 at 0 mA, P2)."""
    if mode is AmplifierMode.PROFILE_POSITION:
        return AmplifierMode.POSITION
    if mode is AmplifierMode.DISABLED:
        return AmplifierMode.CURRENT
    return mode


def wire_mode(mode: AmplifierMode) -> AmplifierMode:
    """The 0x6060 value an amplifier runs for a commanded ``mode`` (DISABLED -> CURRENT)."""
    return AmplifierMode.CURRENT if mode is AmplifierMode.DISABLED else mode


def normalise_modes(modes) -> tuple[AmplifierMode, ...]:
    """One mode for every motor (a single mode) or the 23 modes in wiring order (Table
    K.1), checked against :data:`PLAN_MODES`; POSITION and PROFILE_POSITION exclude each
    other (both map the J.2 bytes, to 0x2062 or 0x607A)."""
    if isinstance(modes, AmplifierMode | int) and not isinstance(modes, bool):
        modes = (modes,) * len(MOTORS_BY_INDEX)
    out = tuple(AmplifierMode(int(m)) for m in modes)
    if len(out) != len(MOTORS_BY_INDEX):
        raise ValueError(f"PDO plan needs {len(MOTORS_BY_INDEX)} motor modes, got {len(out)}")
    for m, mode in zip(MOTORS_BY_INDEX, out, strict=True):
        if mode not in PLAN_MODES:
            raise ValueError(f"PDO plan: motor {m.name} mode {mode.name} is not one of "
                             f"{[x.name.lower() for x in PLAN_MODES]}")
    if AmplifierMode.POSITION in out and AmplifierMode.PROFILE_POSITION in out:
        raise ValueError("PDO plan mixes position and profile position mode: both use the "
                         "J.2 bytes (0x2062 / 0x607A); choose one")
    return out


@dataclass(frozen=True)
class CommandFrame:
    """One command RxPDO: COB-ID, bus, the joints whose set-points it carries in byte order,
    the set-point size in bytes (4 for position/velocity, 2 for current) and its family
    (VELOCITY J.1, POSITION J.2, CURRENT J.3)."""

    cob_id: int
    bus: int
    joints: tuple[Joint, ...]
    slot_bytes: int
    family: AmplifierMode = AmplifierMode.POSITION

    @property
    def dlc(self) -> int:
        return self.slot_bytes * len(self.joints)

    def offset_of(self, joint: Joint) -> int:
        return self.joints.index(joint) * self.slot_bytes

    @property
    def motors(self) -> tuple[MotorSlot, ...]:
        return tuple(m for j in self.joints for m in motors_of_joint(j))


def family_frames(family: AmplifierMode) -> tuple[CommandFrame, ...]:
    """Every frame of one family (Table J.1, J.2 or J.3)."""
    base, frames, bits = _FAMILY_FRAMES[family]
    return tuple(CommandFrame(base + number, motors_of_joint(joints[0])[0].can_bus, joints,
                              bits // 8, family) for number, joints in frames)


_ALL_FRAMES = {f: family_frames(f) for f in FAMILIES}


@dataclass(frozen=True)
class PdoMapping:
    """One PDO of one node: number 1..4, COB-ID, mapped (index, subindex, bits), enabled."""

    number: int
    cob_id: int
    entries: tuple[tuple[int, int, int], ...]
    enabled: bool = True

    @property
    def dlc(self) -> int:
        return sum(bits for _, _, bits in self.entries) // 8


@dataclass(frozen=True)
class BusBudget:
    """Frames and bits one bus carries per cycle (seed eq. 3.1, bit-level)."""

    bus: int
    frames_per_cycle: int
    bits_per_cycle_nominal: int  # without stuffing
    bits_per_cycle_worst: int  # worst-case stuffing
    period_s: float
    bitrate_bps: int = BITRATE_BPS

    @property
    def bus_time_worst_s(self) -> float:
        return self.bits_per_cycle_worst / self.bitrate_bps

    @property
    def occupancy_fraction(self) -> float:
        """Worst-case busy time / cycle period."""
        return self.bus_time_worst_s / self.period_s

    def to_json(self) -> dict:
        return {"bus": self.bus, "frames_per_cycle": self.frames_per_cycle,
                "bits_per_cycle_nominal": self.bits_per_cycle_nominal,
                "bits_per_cycle_worst": self.bits_per_cycle_worst,
                "bus_time_worst_ms": round(self.bus_time_worst_s * 1e3, 6),
                "occupancy_fraction": round(self.occupancy_fraction, 6)}


def tx_pdos_for(measurements: frozenset[Measurement] | set[Measurement]) -> tuple[TxPdo, ...]:
    """The fewest Table J.7 TxPDOs that carry every requested measurement (J.7 order)."""
    wanted = frozenset(measurements)
    for n in range(len(TxPdo) + 1):
        for combo in itertools.combinations(TxPdo, n):
            if wanted <= {f for tx in combo for f in tx.fields}:
                return combo
    raise AssertionError("Table J.7 carries every measurement")


@dataclass(frozen=True)
class PdoPlan:
    """The cyclic traffic of all five buses for per-motor command modes and one TxPDO
    selection.

    ``mode``: one :class:`AmplifierMode` for every motor, or the 23 modes in wiring order
    (Table K.1); normalised to the single mode when all are equal.  :attr:`modes` is the
    per-motor tuple.  Every amplifier maps the slot of its joint in all three command
    families (RxPDO 1: J.1 velocity 0x206B, RxPDO 2: J.2 position 0x2062 - profile
    position 0x607A when the plan has profile-position motors, RxPDO 3: J.3 current
    0x2030) and RxPDO 4 = the control word frame 0x501 extended by one mode byte (0x6060)
    per amplifier of the bus (P1).  Each cycle only the frames of the families in use are
    sent, each frame when at least one of its joints has a motor in that family; the
    modes given here are what the budget counts and what the amplifiers start in."""

    mode: AmplifierMode | tuple[AmplifierMode, ...] = AmplifierMode.POSITION
    tx_pdos: tuple[TxPdo, ...] = (TxPdo.TX1, TxPdo.TX2, TxPdo.TX3)
    name: str = "seed"

    def __post_init__(self) -> None:
        try:
            modes = normalise_modes(self.mode)
        except ValueError as exc:
            raise ValueError(f"PDO plan mode must be one of "
                             f"{[m.name.lower() for m in COMMAND_MODES]} (per motor also "
                             f"disabled): {exc}") from None
        if all(m is AmplifierMode.DISABLED for m in modes):
            raise ValueError("PDO plan mode must be one of "
                             f"{[m.name.lower() for m in COMMAND_MODES]}, got every motor "
                             "disabled")
        object.__setattr__(self, "modes", modes)
        object.__setattr__(self, "mode", modes[0] if len(set(modes)) == 1 else modes)
        if len(set(self.tx_pdos)) != len(self.tx_pdos):
            raise ValueError("PDO plan lists a TxPDO twice")
        for frames in _ALL_FRAMES.values():
            for frame in frames:
                buses = {m.can_bus for m in frame.motors}
                if buses != {frame.bus}:
                    raise AssertionError(f"frame {frame.cob_id:#x} spans buses {buses}")

    # ---- presets -------------------------------------------------------------------------
    @classmethod
    def preset(cls, name: str, mode=AmplifierMode.POSITION) -> PdoPlan:
        """``seed`` (all three J.7 TxPDOs), ``all`` (every measurement once: 0x180+0x280),
        ``position_velocity`` (0x180 only: current and potentiometer switched off)."""
        try:
            tx = PRESETS[name]
        except KeyError:
            from aaubot.errors import ConfigError

            raise ConfigError(f"unknown PDO plan {name!r}; plans: {', '.join(PRESETS)}") \
                from None
        return cls(mode, tx, name)

    @classmethod
    def for_measurements(cls, measurements: set[Measurement],
                         mode=AmplifierMode.POSITION) -> PdoPlan:
        names = "+".join(sorted(m.value for m in measurements)) or "none"
        return cls(mode, tx_pdos_for(measurements), names)

    def with_modes(self, modes) -> PdoPlan:
        """The same TxPDO selection with other per-motor modes."""
        return PdoPlan(modes, self.tx_pdos, self.name)

    # ---- contents ------------------------------------------------------------------------
    @property
    def measurements(self) -> frozenset[Measurement]:
        return frozenset(f for tx in self.tx_pdos for f in tx.fields)

    @property
    def uniform_mode(self) -> AmplifierMode | None:
        """The one mode of every motor, None for a mixed plan."""
        return self.mode if isinstance(self.mode, AmplifierMode) else None

    @property
    def position_mode(self) -> AmplifierMode:
        """What the J.2 bytes set: PROFILE_POSITION (0x607A) if a motor of the plan runs
        profile position mode, else POSITION (0x2062)."""
        return AmplifierMode.PROFILE_POSITION if AmplifierMode.PROFILE_POSITION in \
            self.modes else AmplifierMode.POSITION

    @property
    def accepted_modes(self) -> frozenset[AmplifierMode]:
        """Modes a command may give a motor at run time (the mode byte switches them)."""
        return frozenset({AmplifierMode.VELOCITY, AmplifierMode.CURRENT,
                          AmplifierMode.DISABLED, self.position_mode})

    def command_frames_for(self, modes) -> tuple[CommandFrame, ...]:
        """The command frames one cycle sends for per-motor ``modes``, in J.1, J.2, J.3
        order: a frame is sent when one of its joints has a motor in the frame's family."""
        modes = normalise_modes(modes)
        used = {f: set() for f in FAMILIES}
        for m, mode in zip(MOTORS_BY_INDEX, modes, strict=True):
            used[family_of(mode)].add(m.joint)
        return tuple(fr for fam in FAMILIES for fr in _ALL_FRAMES[fam]
                     if used[fam].intersection(fr.joints))

    @cached_property
    def command_frames(self) -> tuple[CommandFrame, ...]:
        return self.command_frames_for(self.modes)

    def setpoint_object_of(self, family: AmplifierMode) -> tuple[int, int, int]:
        """(index, subindex, bits) the family's slot maps to (firmware 9.4, 9.9, 9.11)."""
        if family is AmplifierMode.VELOCITY:
            return (int(Obj.VELOCITY_MODE_SETTING), 0, 32)
        if family is AmplifierMode.CURRENT:
            return (int(Obj.CURRENT_MODE_SETTING), 0, 16)
        if self.position_mode is AmplifierMode.PROFILE_POSITION:
            return (int(Obj.TARGET_POSITION), 0, 32)
        return (int(Obj.POSITION_MODE_SETTING), 0, 32)

    @property
    def setpoint_object(self) -> tuple[int, int, int]:
        """The set-point object of a uniform plan's mode."""
        mode = self.uniform_mode
        if mode is None:
            raise ValueError("a mixed plan has one set-point object per family")
        return self.setpoint_object_of(family_of(mode))

    @staticmethod
    def controlwords_for(modes) -> int:
        """1; 2 when a motor runs profile position mode (new set-point bit 4 needs a
        rising edge each cycle: 0x002F then 0x003F; deviation C4)."""
        return 2 if AmplifierMode.PROFILE_POSITION in tuple(modes) else 1

    @property
    def controlwords_per_cycle(self) -> int:
        return self.controlwords_for(self.modes)

    def command_frame_of(self, joint: Joint, family: AmplifierMode | None = None
                         ) -> CommandFrame:
        """The frame of ``family`` (default: the uniform plan's) carrying ``joint``."""
        if family is None:
            mode = self.uniform_mode
            family = family_of(mode) if mode is not None else AmplifierMode.POSITION
        for frame in _ALL_FRAMES[family_of(family)]:
            if joint in frame.joints:
                return frame
        raise KeyError(f"{joint.joint_name} has no command frame")

    @staticmethod
    def controlword_dlc(bus: int) -> int:
        """Control word (2 bytes) + one mode byte per amplifier of ``bus`` (P1)."""
        return 2 + sum(1 for m in MOTORS_BY_INDEX if m.can_bus == bus)

    @staticmethod
    def mode_byte_offset(motor: MotorSlot) -> int:
        """Byte of ``motor``'s mode in the control frame: 2 + rank of its node ID on its
        bus."""
        ids = sorted(m.node_id for m in MOTORS_BY_INDEX if m.can_bus == motor.can_bus)
        return 2 + ids.index(motor.node_id)

    def rx_mappings(self, motor: MotorSlot) -> tuple[PdoMapping, ...]:
        """RxPDO 1-3 = this motor's joint slot in J.1, J.2, J.3 (fillers first, C3);
        RxPDO 4 = control word + fillers + this amplifier's mode byte (0x6060, P1)."""
        out = []
        for fam in FAMILIES:
            frame = self.command_frame_of(motor.joint, fam)
            entries = _FILLERS[frame.offset_of(motor.joint)] + (self.setpoint_object_of(fam),)
            out.append(PdoMapping(_FAMILY_RXPDO[fam], frame.cob_id, entries))
        skip = self.mode_byte_offset(motor) - 2
        out.append(PdoMapping(RXPDO_CONTROL, COB_CONTROLWORD,
                              ((int(Obj.CONTROLWORD), 0, 16),) + _FILLERS[skip]
                              + ((int(Obj.MODES_OF_OPERATION), 0, 8),)))
        return tuple(out)

    def tx_mappings(self, motor: MotorSlot) -> tuple[PdoMapping, ...]:
        """TxPDO1..3 of Table J.7; the ones not in this plan are mapped but disabled."""
        return tuple(PdoMapping(tx.value, tx.cob_id(motor.node_id),
                                tuple(f.mapping for f in tx.fields), tx in self.tx_pdos)
                     for tx in TxPdo)

    def motors_on_bus(self, bus: int) -> tuple[MotorSlot, ...]:
        return tuple(m for m in MOTORS_BY_INDEX if m.can_bus == bus)

    def command_cycle_frames(self, bus: int, modes=None) -> tuple[FrameBudget, ...]:
        """The command frames and control word(s) one cycle sends on ``bus``."""
        modes = self.modes if modes is None else normalise_modes(modes)
        frames = self.command_frames if modes == self.modes else \
            self.command_frames_for(modes)
        out = [FrameBudget.of(f.cob_id, f.dlc) for f in frames if f.bus == bus]
        out += [FrameBudget.of(COB_CONTROLWORD, self.controlword_dlc(bus))] * \
            self.controlwords_for(modes)
        return tuple(out)

    def cycle_frames(self, bus: int, modes=None) -> tuple[FrameBudget, ...]:
        """The frames of one cycle on ``bus`` in the order they are queued."""
        if bus not in BUSES:
            raise ValueError(f"bus must be one of {BUSES}, got {bus}")
        frames = [FrameBudget.of(COB_SYNC, 0)]
        for m in self.motors_on_bus(bus):
            frames += [FrameBudget.of(tx.cob_id(m.node_id), tx.dlc) for tx in self.tx_pdos]
        frames += self.command_cycle_frames(bus, modes)
        return tuple(frames)

    def budget(self, rate_hz: float, bitrate_bps: int = BITRATE_BPS) -> tuple[BusBudget, ...]:
        """Per-bus worst-case bits per cycle at ``rate_hz`` (seed eq. 3.1, exact frames)."""
        if not rate_hz > 0:
            raise ValueError(f"rate must be > 0 Hz, got {rate_hz}")
        out = []
        for bus in BUSES:
            frames = self.cycle_frames(bus)
            out.append(BusBudget(bus, len(frames), sum(f.nominal_bits for f in frames),
                                 sum(f.worst_bits for f in frames), 1.0 / rate_hz, bitrate_bps))
        return tuple(out)

    def max_rate_hz(self, bitrate_bps: int = BITRATE_BPS) -> float:
        """Highest cycle rate at which the busiest bus carries its worst-case cycle:
        bitrate / max_bus(bits_per_cycle_worst)."""
        worst = max(sum(f.worst_bits for f in self.cycle_frames(b)) for b in BUSES)
        return bitrate_bps / worst

    def describe(self) -> dict:
        counts = {m.name.lower(): self.modes.count(m) for m in PLAN_MODES if m in self.modes}
        return {"name": self.name,
                "mode": self.uniform_mode.name.lower() if self.uniform_mode else "mixed",
                "motor_modes": counts,
                "position_mode": self.position_mode.name.lower(),
                "tx_pdos": [f"0x{tx.cob_base:03X}+node" for tx in self.tx_pdos],
                "measurements": sorted(m.value for m in self.measurements),
                "switched_off": sorted(m.value for m in Measurement
                                       if m not in self.measurements),
                "command_frames": [f"0x{f.cob_id:03X}" for f in self.command_frames],
                "controlwords_per_cycle": self.controlwords_per_cycle,
                "controlword_dlc": {b: self.controlword_dlc(b) for b in BUSES}}


PRESETS: dict[str, tuple[TxPdo, ...]] = {
    "seed": (TxPdo.TX1, TxPdo.TX2, TxPdo.TX3),
    "all": (TxPdo.TX1, TxPdo.TX2),
    "position_velocity": (TxPdo.TX1,),
}


__all__ = ["BUSES", "COB_CONTROLWORD", "COMMAND_MODES", "FAMILIES", "PLAN_MODES", "PRESETS",
           "RXPDO_CONTROL", "BusBudget", "CommandFrame", "Measurement", "PdoMapping",
           "PdoPlan", "TxPdo", "family_frames", "family_of", "normalise_modes", "tx_pdos_for",
           "wire_mode"]
