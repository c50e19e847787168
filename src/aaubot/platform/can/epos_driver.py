"""EPOS/CANopen driver for the 23 amplifiers on five buses (seed 4.6, App. J, K).

Built on python-can (any :class:`can.BusABC`: a PEAK adapter, python-can ``virtual``, the
simulated buses of :mod:`~aaubot.platform.can.simbus` or the loopback hub of
:mod:`~aaubot.platform.can.hub`) and ``canopen`` (``RemoteNode`` SDO client with the maxon
EDS, NMT master, PDO maps written with ``canopen``'s ``PdoMap.save``).

Start-up (pre-operational, by SDO; seed 4.6.1): disable, mode of operation (0x6060), the
PDO plan's mappings (0x1400-0x1A03, transmission type 1 for the TxPDOs), position-loop
gains (0x60FB, seed Table 7.1), velocity gains (0x60F9, P3), current limits (0x6410,
deviation D7), software position limits (0x607D, Table 5.3), following-error window
(0x6065, default 2000 qc = the seed's "2000 ticks", 7.5), profile parameters, and the
heartbeat consumer (0x1016.1 = master node ID 0x7F, ``heartbeat_consumer_ms``); then NMT
start and shutdown -> enable through the control word PDO 0x501.

Error control (CiA 301 heartbeat, firmware spec 14.11): the driver is the heartbeat
producer (COB-ID 0x77F, state 0x05, every ``heartbeat_producer_ms``), sent from the thread
that runs the cycle (its waits included), so a dead or wedged master falls silent and every
amplifier switches its power stage off within ``heartbeat_consumer_ms`` (+ the consumer's
check interval) of the last heartbeat.

Emergency stop (:meth:`EposDriver.emergency_stop`): the control word "quick stop" (0x0002)
on every bus at once and in every later cycle instead of the commands; latched for the
life of the driver.

The cycle (seed 3.2.4, Fig. 4.9): SYNC on every bus -> TxPDOs (Table J.7) arrive -> the
RxPDO commands (J.1-J.3, the frames of the modes in use) -> the control word with one mode
byte per amplifier (J.4, deviation P1: modes are per motor and switch with their
set-points).  A sample counts only if its TxPDO arrived after that cycle's SYNC was on
the bus and before the read deadline (the latest moment that still leaves the bus time
for the command frames).

Faults (DESIGN.md: degrade to a safe state, never crash with amplifiers enabled): an EMCY
(0x8611 following error, 0x8210 PDO length, ...), an SDO timeout or abort during
configuration, a bus-off on send, a node that stays silent for ``watchdog_cycles``
cycles (unplugged) -> every amplifier is disabled (control word 0x0000 "disable voltage"
on every bus that still works), the reason is logged and kept in :attr:`EposDriver.faults`.
Frames with COB-IDs that belong to nothing in the plan are counted and reported.

Units at the API: joint-side rad and rad/s (seed sign convention), motor current A;
converted with the gear ratios of seed Table 5.2 (:mod:`~aaubot.platform.can.units`).
"""

from __future__ import annotations

import logging
import math
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum

import can
import canopen
import numpy as np
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from aaubot.errors import DeviceError
from aaubot.platform.can.epos_emulator import PositionRegulatorGains, VelocityRegulatorGains
from aaubot.platform.can.od import (
    COB_EMCY_BASE,
    COB_HEARTBEAT,
    COB_NMT,
    COB_SDO_RX,
    COB_SDO_TX,
    COB_SYNC,
    MASTER_NODE_ID,
    PDO_COB_ID_INVALID,
    Controlword,
    DriveState,
    EmcyCode,
    Obj,
    load_object_dictionary,
)
from aaubot.platform.can.plan import (
    BUSES,
    COB_CONTROLWORD,
    FAMILIES,
    PdoPlan,
    TxPdo,
    family_frames,
    family_of,
    normalise_modes,
    wire_mode,
)
from aaubot.platform.can.simbus import SimCanEndpoint
from aaubot.platform.can.timing import BITRATE_BPS
from aaubot.platform.can.units import joint_units, pot_angle_of_mv
from aaubot.robot.description import MOTORS, default_description
from aaubot.robot.joints import N_JOINTS, Joint
from aaubot.robot.wiring import MOTORS_BY_INDEX, N_MOTORS, MotorSlot
from aaubot.robotio.interface import AmplifierMode

log = logging.getLogger(__name__)

SEED_POSITION_GAINS = PositionRegulatorGains(kp=100, ki=10, kd=200, velocity_feedforward=1600,
                                             acceleration_feedforward=1000)
"""Seed Table 7.1 (P 100, I 10, D 200, K_omega 1600 uA/(rad/s), K_alpha 1000 uA/(rad/s^2))."""

DEFAULT_VELOCITY_GAINS = VelocityRegulatorGains(kp_ma_per_rad_s=20, ki_ma_per_rad=500)
"""0x60F9 = the virtual robot's default velocity PI (0.02 A/(rad/s), 0.5 A/rad; V2, P3)."""


HEARTBEAT_PRODUCER_MS = 20
"""The master's heartbeat period (ms)."""
HEARTBEAT_CONSUMER_MS = 1000
"""Every amplifier's heartbeat consumer time for the master (0x1016.1, ms): with no master
heartbeat for this long the amplifier disables its power stage.  Fifty producer periods,
for the emulated platform on this loaded 2-core host: with 200 ms, `platform up --emulate`
tripped in normal operation at load 11-18 (the emulation process, starved, received the
heartbeats late; docs/platform.md).  On the robot, commission a few producer periods."""


class FaultReason(Enum):
    EMCY = "emcy"
    FOLLOWING_ERROR = "following_error"
    SDO_TIMEOUT = "sdo_timeout"
    SDO_ABORT = "sdo_abort"
    BUS_OFF = "bus_off"
    DEVICE_SILENT = "device_silent"
    ENABLE_FAILED = "enable_failed"
    EMERGENCY_STOP = "emergency_stop"
    ENCODER_POTENTIOMETER = "encoder_potentiometer"  # the watch (platform.watch), layer 2


@dataclass(frozen=True)
class DriverFault:
    """Why the driver went to its safe state."""

    reason: FaultReason
    detail: str
    bus: int | None = None
    node_id: int | None = None
    code: int | None = None
    time_s: float = 0.0

    def to_json(self) -> dict:
        return {"reason": self.reason.value, "detail": self.detail, "bus": self.bus,
                "node_id": self.node_id,
                "code": None if self.code is None else f"0x{self.code:04X}"}


@dataclass(frozen=True)
class DriverConfig:
    """Settings of the driver; defaults reproduce the seed."""

    plan: PdoPlan = field(default_factory=PdoPlan)
    rate_hz: float = 250.0  # seed 3.1 (Johnnie's 250 Hz)
    gains: PositionRegulatorGains = SEED_POSITION_GAINS
    velocity_gains: VelocityRegulatorGains = DEFAULT_VELOCITY_GAINS  # 0x60F9 (P3)
    max_following_error_qc: int = 2000  # seed 7.5 "2000 ticks" (0x6065 default)
    sdo_timeout_s: float = 0.3
    watchdog_cycles: int = 5  # consecutive cycles without a node's TxPDO -> silent; 0 = off
    profile_velocity_rpm: int = 5000  # profile position mode (0x6081)
    profile_acceleration_rpm_s: int = 100_000  # 0x6083 / 0x6084
    enable_timeout_s: float = 0.5
    # error control (CiA 301 heartbeat): the master produces, every amplifier consumes
    heartbeat_producer_ms: int = HEARTBEAT_PRODUCER_MS
    heartbeat_consumer_ms: int = HEARTBEAT_CONSUMER_MS  # 0x1016.1 time; 0 = off
    master_node_id: int = MASTER_NODE_ID

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise ValueError(f"rate must be > 0 Hz, got {self.rate_hz}")
        if not 0 <= self.heartbeat_consumer_ms <= 0xFFFF or \
                not 0 <= self.heartbeat_producer_ms <= 0xFFFF:
            raise ValueError("heartbeat times are 0..65535 ms (0x1016, 0x1017)")
        if self.heartbeat_consumer_ms and not \
                0 < self.heartbeat_producer_ms < self.heartbeat_consumer_ms:
            raise ValueError("the heartbeat consumer time must exceed the producer time "
                             "(firmware spec 14.11)")
        if self.watchdog_cycles < 0:
            raise ValueError("watchdog_cycles must be >= 0 (0 switches the watchdog off)")

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz


@dataclass
class CycleRecord:
    """One cycle's bookkeeping (for the throughput test, seed App. I)."""

    index: int
    sync_time_s: float
    fresh: np.ndarray  # (23,) bool: every TxPDO of the motor arrived in time


_TX_FORMAT = {TxPdo.TX1: "<ii", TxPdo.TX2: "<ihh", TxPdo.TX3: "<ihh"}


class _BusLink:
    """The driver's side of one bus."""

    def __init__(self, number: int, bus: can.BusABC, motors: tuple[MotorSlot, ...]):
        self.number = number
        self.bus = bus
        self.motors = motors
        self.network = canopen.Network(bus)
        self.notifier: can.Notifier | None = None
        self.sync_tx_time: float | None = None
        self.sync_pending_since: float | None = None
        self.bus_off = False


class EposDriver:
    """Drives the EPOS amplifiers of AAU-BOT1 over up to five CAN buses.

    ``buses`` maps bus number (1..5, Table K.1) to a python-can bus; only the motors on
    the given buses are driven.  ``on_fault`` is called once when the safe state is
    entered."""

    def __init__(self, buses: dict[int, can.BusABC], config: DriverConfig | None = None,
                 on_fault: Callable[[DriverFault], None] | None = None,
                 clock: Callable[[], float] | None = None):
        self.config = config or DriverConfig()
        self.plan = self.config.plan
        unknown = set(buses) - set(BUSES)
        if unknown:
            raise ValueError(f"unknown bus numbers {sorted(unknown)}; buses are {BUSES}")
        self.links = {n: _BusLink(n, b, self.plan.motors_on_bus(n))
                      for n, b in sorted(buses.items())}
        self.motors = tuple(m for link in self.links.values() for m in link.motors)
        if clock is None:  # the bus's clock: model time, or monotonic for a hub client
            first = next(iter(buses.values()))
            clock = first.time if callable(getattr(first, "time", None)) else time.time
        self.clock = clock
        self.on_fault = on_fault
        self.faults: list[DriverFault] = []
        self.safe = False
        self.disabled = False  # disable_all(): power stages off, no fault, still cycling
        self.estop: str | None = None  # emergency_stop(): latched quick stop, its reason
        self.estop_sync: int | None = None  # SYNCs sent when the quick stop went out
        self.syncs_sent = 0
        self.heartbeats_sent = 0
        self._heartbeat_t: float | None = None  # None: not producing yet
        self._heartbeat_lock = threading.Lock()
        self._startup_helper: tuple[threading.Thread, threading.Event] | None = None
        self.unknown_cob_ids: dict[int, int] = {}
        self.cycle_index = 0
        self._lock = threading.RLock()
        self._complete = threading.Event()
        self._cycle_open = False
        self._expected: dict[int, tuple[int, TxPdo]] = {}  # COB-ID -> (motor index, TxPDO)
        self._known: set[int] = set()
        # Latest measurement per motor (EPOS units) and freshness of this cycle.
        self.position_qc = np.zeros(N_MOTORS, dtype=np.int64)
        self.velocity_rpm = np.zeros(N_MOTORS, dtype=np.int64)
        self.current_ma = np.zeros(N_MOTORS, dtype=np.int64)
        self.pot_mv = np.zeros(N_MOTORS, dtype=np.int64)
        self.amplifier_fault = np.zeros(N_MOTORS, dtype=bool)
        # nodes whose heartbeat consumer this driver has commissioned (0x1016); a life-guard
        # EMCY from any other node is about an earlier master (see _emcy_callback)
        self._commissioned: set[int] = set()
        self.preexisting_emcy: list[tuple[int, int]] = []  # (node ID, code), not faults
        self._received: dict[int, float] = {}  # COB-ID -> timestamp this cycle
        self._silent_cycles = np.zeros(N_MOTORS, dtype=np.int64)
        self._active = np.zeros(N_MOTORS, dtype=bool)
        for m in self.motors:
            self._active[m.index] = True
        # Commands per motor (Table K.1 order): mode, joint-side position (rad) and
        # velocity (rad/s), motor current (A); until the first one the measured positions
        # are held in the plan's position mode.
        self._hold_modes = (self.plan.position_mode,) * N_MOTORS
        self._command_modes: tuple[AmplifierMode, ...] = self._hold_modes
        self._command_position = np.zeros(N_MOTORS)
        self._command_velocity = np.zeros(N_MOTORS)
        self._command_current_a = np.zeros(N_MOTORS)
        self._have_command = False
        self._sent_modes: tuple[AmplifierMode, ...] = self._hold_modes
        self.mode_switches = 0  # cycles in which a motor changed mode (mode byte, P1)
        self.current_slot_conflicts = 0  # dual joint, both motors current, unequal (C8)
        self._build_tables()
        self._connect()

    # ---- set-up ------------------------------------------------------------------------
    def _build_tables(self) -> None:
        self._tpdo_layout: dict[int, tuple[int, str, TxPdo]] = {}  # COB-ID -> dlc, fmt, tx
        for m in self.motors:
            for tx in self.plan.tx_pdos:
                self._expected[tx.cob_id(m.node_id)] = (m.index, tx)
                self._tpdo_layout[tx.cob_id(m.node_id)] = (tx.dlc, _TX_FORMAT[tx], tx)
            for base in (COB_EMCY_BASE, COB_SDO_TX, COB_SDO_RX, COB_HEARTBEAT):
                self._known.add(base + m.node_id)
        self._known |= {COB_NMT, COB_SYNC, COB_CONTROLWORD}
        self._known |= {f.cob_id for fam in FAMILIES for f in family_frames(fam)}
        self._known |= set(self._expected)
        self._n_expected = {n: sum(1 for cob, (i, _) in self._expected.items()
                                   if MOTORS_BY_INDEX[i].can_bus == n) for n in self.links}

    def _connect(self) -> None:
        for link in self.links.values():
            for m in link.motors:
                node = canopen.RemoteNode(m.node_id, load_object_dictionary(m.node_id))
                node.sdo.RESPONSE_TIMEOUT = self.config.sdo_timeout_s
                node.sdo.MAX_RETRIES = 1  # one attempt (canopen counts attempts, not retries)
                link.network.add_node(node)
                node.emcy.add_callback(self._emcy_callback(link.number, m.node_id))
            if callable(getattr(link.bus, "add_listener", None)):  # synchronous delivery
                link.bus.add_listener(self._listener(link))
                link.bus.add_tx_listener(self._tx_listener(link))
            else:
                link.notifier = can.Notifier(link.bus, [_FnListener(self._listener(link))], 0.1)

    def _listener(self, link: _BusLink) -> Callable[[can.Message], None]:
        def on_message(msg: can.Message) -> None:
            if msg.is_error_frame or msg.is_remote_frame:
                return
            cob = msg.arbitration_id
            hit = self._expected.get(cob)
            if hit is not None:
                self._on_tpdo(link, cob, hit, msg)
                return
            if cob not in self._known:
                with self._lock:
                    self.unknown_cob_ids[cob] = self.unknown_cob_ids.get(cob, 0) + 1
                return
            link.network.notify(cob, msg.data, msg.timestamp)
        return on_message

    def _tx_listener(self, link: _BusLink) -> Callable[[can.Message], None]:
        def on_tx(msg: can.Message) -> None:
            if msg.arbitration_id == COB_SYNC:
                link.sync_tx_time = msg.timestamp
        return on_tx

    def _emcy_callback(self, bus: int, node_id: int) -> Callable:
        def on_emcy(err) -> None:
            code = int(err.code)
            if code == 0:
                return  # "error reset / no error"
            motor = next(m for m in self.motors if m.node_id == node_id)
            if code == EmcyCode.CAN_LIFE_GUARD and node_id not in self._commissioned:
                # The node's heartbeat consumer still watched an earlier master (a platform
                # restarted on powered amplifiers within the consumer time): its trip is no
                # fault of this master, whose configuration resets it (_configure_node:
                # fault reset after commissioning the consumer; a fault that stays makes
                # the enable fail, naming the node).
                self.preexisting_emcy.append((node_id, code))
                log.warning("EPOS driver: EMCY %s (%#06x) from node %#04x (%s) on bus %d "
                            "before this master commissioned its heartbeat consumer: an "
                            "earlier master's; the configuration's fault reset clears it",
                            EmcyCode.describe(code), code, node_id, motor.name, bus)
                return
            self.amplifier_fault[motor.index] = True
            reason = FaultReason.FOLLOWING_ERROR if code == EmcyCode.FOLLOWING_ERROR \
                else FaultReason.EMCY
            self.enter_safe_state(DriverFault(
                reason, f"EMCY {EmcyCode.describe(code)} ({code:#06x}) from node "
                f"{node_id:#04x} ({motor.name}) on bus {bus}", bus, node_id, code,
                self.clock()))
        return on_emcy

    def node(self, node_id: int) -> canopen.RemoteNode:
        for link in self.links.values():
            if node_id in link.network:
                return link.network[node_id]
        raise KeyError(f"no amplifier {node_id:#x} on the driven buses")

    # ---- configuration (pre-operational, SDO) ------------------------------------------
    def configure(self, parallel: bool = True) -> None:
        """Bring every amplifier to pre-operational and write the configuration by SDO.
        Buses are configured in parallel threads.  Raises :class:`DeviceError` (after
        entering the safe state) on an SDO timeout or abort."""
        errors: list[BaseException] = []

        def run(link: _BusLink) -> None:
            try:
                self._configure_bus(link)
            except BaseException as exc:  # reported below
                errors.append(exc)

        if parallel and len(self.links) > 1:
            threads = [threading.Thread(target=run, args=(link,), name=f"epos-cfg-{n}")
                       for n, link in self.links.items()]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
        else:
            for link in self.links.values():
                run(link)
        if errors:
            exc = errors[0]
            if isinstance(exc, DeviceError):
                raise exc
            raise DeviceError(f"configuration failed: {exc}") from exc

    def _configure_bus(self, link: _BusLink) -> None:
        self._send(link, can.Message(arbitration_id=COB_NMT, is_extended_id=False,
                                     data=bytes([0x80, 0])))
        for m in link.motors:
            try:
                self._configure_node(link, m)
            except SdoCommunicationError as exc:
                fault = DriverFault(FaultReason.SDO_TIMEOUT,
                                    f"no SDO answer from node {m.node_id:#04x} ({m.name}) "
                                    f"on bus {link.number}: {exc}", link.number, m.node_id,
                                    time_s=self.clock())
                self.enter_safe_state(fault)
                raise DeviceError(fault.detail) from exc
            except SdoAbortedError as exc:
                fault = DriverFault(FaultReason.SDO_ABORT,
                                    f"node {m.node_id:#04x} ({m.name}) on bus {link.number} "
                                    f"refused a configuration value: {exc}", link.number,
                                    m.node_id, int(exc.code), self.clock())
                self.enter_safe_state(fault)
                raise DeviceError(fault.detail) from exc

    def _configure_node(self, link: _BusLink, m: MotorSlot) -> None:
        cfg = self.config
        node = link.network[m.node_id]
        sdo = node.sdo
        units = joint_units(m.joint)
        spec = default_description().joint(m.joint)
        motor = MOTORS[spec.motor]
        sdo[Obj.CONTROLWORD].raw = Controlword.FAULT_RESET
        sdo[Obj.CONTROLWORD].raw = Controlword.DISABLE_VOLTAGE
        # start in the position mode: the driver holds the measured positions until the
        # first command, whose mode bytes then switch each amplifier (P1)
        sdo[Obj.MODES_OF_OPERATION].raw = int(self.plan.position_mode)
        sdo[Obj.MAX_FOLLOWING_ERROR].raw = cfg.max_following_error_qc
        g = cfg.gains
        pcp = sdo[Obj.POSITION_CONTROL_PARAMETER]
        pcp[1].raw, pcp[2].raw, pcp[3].raw = g.kp, g.ki, g.kd
        pcp[4].raw, pcp[5].raw = g.velocity_feedforward, g.acceleration_feedforward
        vg = cfg.velocity_gains  # 0x60F9, our unit convention P3
        vcp = sdo[Obj.VELOCITY_CONTROL_PARAMETER]
        vcp[1].raw, vcp[2].raw = vg.kp_ma_per_rad_s, vg.ki_ma_per_rad
        limit_ma = int(motor.max_current_a * 1000)
        sdo[Obj.MOTOR_DATA][1].raw = limit_ma // 2  # continuous current (I2t), D7
        sdo[Obj.MOTOR_DATA][2].raw = limit_ma  # output current limit
        lo, hi = sorted((units.position_qc(spec.lower_rad), units.position_qc(spec.upper_rad)))
        sdo[Obj.SOFTWARE_POSITION_LIMIT][1].raw = lo
        sdo[Obj.SOFTWARE_POSITION_LIMIT][2].raw = hi
        # error control: consume the master's heartbeat (14.11; life guarding 0x100C/0x100D
        # stays 0: the firmware allows only one of the two)
        hb = cfg.heartbeat_consumer_ms
        sdo[Obj.CONSUMER_HEARTBEAT][1].raw = (cfg.master_node_id << 16 | hb) if hb else 0
        self._commissioned.add(m.node_id)
        if any(n == m.node_id for n, _ in self.preexisting_emcy):
            # an earlier master's consumer tripped during this configuration: reset again
            sdo[Obj.CONTROLWORD].raw = Controlword.FAULT_RESET
            sdo[Obj.CONTROLWORD].raw = Controlword.DISABLE_VOLTAGE
        if self.plan.position_mode is AmplifierMode.PROFILE_POSITION:
            sdo[Obj.PROFILE_VELOCITY].raw = cfg.profile_velocity_rpm
            sdo[Obj.PROFILE_ACCELERATION].raw = cfg.profile_acceleration_rpm_s
            sdo[Obj.PROFILE_DECELERATION].raw = cfg.profile_acceleration_rpm_s
        self._write_pdo_maps(link, node, m)

    def _write_pdo_maps(self, link: _BusLink, node: canopen.RemoteNode, m: MotorSlot) -> None:
        rx = {p.number: p for p in self.plan.rx_mappings(m)}
        tx = {p.number: p for p in self.plan.tx_mappings(m)}
        for maps, plan_maps, is_tx in ((node.rpdo, rx, False), (node.tpdo, tx, True)):
            maps.read(from_od=True)
            for number in range(1, 5):
                pdo_map = maps[number]
                p = plan_maps.get(number)
                if p is None or not p.enabled:
                    cob = pdo_map.cob_id if p is None else p.cob_id
                    pdo_map.com_record[1].raw = cob | PDO_COB_ID_INVALID
                    continue
                pdo_map.clear()
                for index, subindex, bits in p.entries:
                    pdo_map.add_variable(index, subindex, bits)
                pdo_map.cob_id = p.cob_id
                pdo_map.trans_type = 1 if is_tx else 255  # TxPDO: synchronous, every SYNC
                pdo_map.inhibit_time = None
                pdo_map.event_timer = None
                pdo_map.enabled = True
                pdo_map.rtr_allowed = not is_tx
                pdo_map.save()
                try:  # the driver decodes PDOs itself (fast path); drop canopen's decoder
                    link.network.unsubscribe(pdo_map.cob_id, pdo_map.on_message)
                except (KeyError, ValueError):
                    pass

    # ---- operation ---------------------------------------------------------------------
    def start(self) -> None:
        """NMT start, then shutdown -> enable operation through the control word PDO, and
        check every statusword by SDO.  Raises :class:`DeviceError` if one stays off."""
        self._check_not_safe()
        self.begin_startup_heartbeat()
        try:
            self._start_enable()
        finally:
            self._end_startup_heartbeat()

    def begin_startup_heartbeat(self) -> None:
        """Produce the heartbeat from now on (the consumers start with it).  Start-up is SDO
        traffic of unknown length (a loaded host, a slow node): a helper thread keeps the
        heartbeat until :meth:`start` returns; then the cycle thread owns it.  A real-time
        master calls this before :meth:`configure` too (the CAN server does): amplifiers
        that a master before it left consuming its heartbeat (a platform restarted on
        them) would otherwise time out during the configuration and homing and send EMCY
        0x8130 (life guard) to this driver."""
        if self._startup_helper is not None:
            return
        if self._heartbeat_t is None:
            self._heartbeat_t = -math.inf
        done = threading.Event()
        helper = threading.Thread(target=self._startup_heartbeat, args=(done,), daemon=True,
                                  name="epos-heartbeat-startup")
        self._startup_helper = (helper, done)
        helper.start()

    def _end_startup_heartbeat(self) -> None:
        pair, self._startup_helper = self._startup_helper, None
        if pair is not None:
            pair[1].set()
            pair[0].join(1.0)

    def _startup_heartbeat(self, done: threading.Event) -> None:
        period = self.config.heartbeat_producer_ms / 1000.0
        if period <= 0:
            return
        while not done.is_set():
            with self._heartbeat_lock:
                self.heartbeat()
            done.wait(period / 2)

    def _start_enable(self) -> None:
        for link in self.links.values():
            self._send(link, can.Message(arbitration_id=COB_NMT, is_extended_id=False,
                                         data=bytes([0x01, 0])))
        self._hold_measured()
        for cw in (Controlword.SHUTDOWN, Controlword.ENABLE_OPERATION):
            for link in self.links.values():
                self._send_controlword(link, int(cw))
            self._settle(0.01)
        deadline = time.monotonic() + self.config.enable_timeout_s
        pending = list(self.motors)
        while pending:
            m = pending[0]
            try:
                sw = self.node(m.node_id).sdo[Obj.STATUSWORD].raw
            except SdoCommunicationError as exc:
                self._raise_fault(FaultReason.SDO_TIMEOUT, f"no statusword from node "
                                  f"{m.node_id:#04x} ({m.name}): {exc}", m)
            if DriveState.from_statusword(sw) == DriveState.OPERATION_ENABLED:
                pending.pop(0)
            elif time.monotonic() > deadline:
                self._raise_fault(FaultReason.ENABLE_FAILED,
                                  f"node {m.node_id:#04x} ({m.name}) did not enable: "
                                  f"statusword {sw:#06x}", m)
            else:
                self._settle(0.005)
            self.heartbeat()

    def _raise_fault(self, reason: FaultReason, detail: str, m: MotorSlot) -> None:
        fault = DriverFault(reason, detail, m.can_bus, m.node_id, time_s=self.clock())
        self.enter_safe_state(fault)
        raise DeviceError(detail)

    def _settle(self, seconds: float) -> None:
        self.heartbeat()
        first = next(iter(self.links.values())).bus
        if isinstance(first, SimCanEndpoint) and not first.sim.scheduler.realtime:
            sched = first.sim.scheduler
            if sched.running:
                sched.wait_idle(1.0)  # free-running: model time jumps, just let it drain
            else:
                sched.run_until(sched.now + seconds)
            return
        time.sleep(seconds)

    def _hold_measured(self) -> None:
        """Until the controller commands, hold where the amplifiers are (by SDO)."""
        for m in self.motors:
            try:
                qc = self.node(m.node_id).sdo[Obj.POSITION_ACTUAL].raw
            except SdoCommunicationError as exc:
                self._raise_fault(FaultReason.SDO_TIMEOUT, f"no position from node "
                                  f"{m.node_id:#04x} ({m.name}): {exc}", m)
            self.position_qc[m.index] = qc

    def set_command(self, modes, position_rad: np.ndarray, velocity_rad_s: np.ndarray,
                    current_a: np.ndarray) -> None:
        """Per-motor command (23 each, Table K.1 order): mode, joint-side position (rad,
        position modes), joint-side velocity (rad/s, velocity mode), motor current (A,
        current mode).  Each mode must be one the plan maps (:attr:`PdoPlan.accepted_modes`);
        a single DISABLED motor runs current mode at 0 mA (P2)."""
        modes = normalise_modes(modes)
        bad = [m for m in modes if m not in self.plan.accepted_modes]
        if bad:
            k = modes.index(bad[0])
            raise ValueError(f"motor {MOTORS_BY_INDEX[k].name}: mode {bad[0].name} is not "
                             f"mapped by the PDO plan (J.2 carries "
                             f"{self.plan.position_mode.name})")
        arrays = []
        for name, v in (("positions", position_rad), ("velocities", velocity_rad_s),
                        ("currents", current_a)):
            v = np.asarray(v, dtype=float)
            if v.shape != (N_MOTORS,):
                raise ValueError(f"motor {name} must be {N_MOTORS} values")
            arrays.append(v)
        pos, vel, cur = arrays
        for name, v, fam in (("position", pos, AmplifierMode.POSITION),
                             ("velocity", vel, AmplifierMode.VELOCITY),
                             ("current", cur, AmplifierMode.CURRENT)):
            used = np.array([family_of(m) is fam and m is not AmplifierMode.DISABLED
                             for m in modes])
            if not np.all(np.isfinite(v[used])):
                k = int(np.flatnonzero(used & ~np.isfinite(v))[0])
                raise ValueError(f"motor {MOTORS_BY_INDEX[k].name}: {name} set-point is not "
                                 "finite")
        with self._lock:
            self._command_modes = modes
            self._command_position = np.where(np.isfinite(pos), pos, 0.0)
            self._command_velocity = np.where(np.isfinite(vel), vel, 0.0)
            self._command_current_a = np.where(np.isfinite(cur), cur, 0.0)
            self._have_command = True

    def set_joint_setpoints(self, values: np.ndarray) -> None:
        """Joint-side set-points in seed order 1..19 for a uniform plan: rad (position
        modes) or rad/s (velocity mode).  Both motors of a dual joint get the same
        set-point (Table J.1/J.2)."""
        values = np.asarray(values, dtype=float)
        if values.shape != (N_JOINTS,) or not np.all(np.isfinite(values)):
            raise ValueError(f"joint set-points must be {N_JOINTS} finite values")
        mode = self.plan.uniform_mode
        if mode is None or mode is AmplifierMode.CURRENT:
            raise ValueError("set_joint_setpoints needs a uniform position or velocity plan; "
                             "use set_command")
        motor = np.array([values[m.joint.index] for m in MOTORS_BY_INDEX])
        z = np.zeros(N_MOTORS)
        if mode is AmplifierMode.VELOCITY:
            self.set_command(mode, z, motor, z)
        else:
            self.set_command(mode, motor, z, z)

    def set_motor_currents(self, current_a: np.ndarray) -> None:
        """Per-motor currents (23, A), every motor in current mode.  Table J.3 carries one
        current per joint, heard by both motors of a dual joint: their mean is sent
        (deviation C8)."""
        current_a = np.asarray(current_a, dtype=float)
        if current_a.shape != (N_MOTORS,) or not np.all(np.isfinite(current_a)):
            raise ValueError(f"motor currents must be {N_MOTORS} finite values")
        z = np.zeros(N_MOTORS)
        self.set_command(AmplifierMode.CURRENT, z, z, current_a)

    # ---- the cycle ---------------------------------------------------------------------
    @property
    def command_reserve_s(self) -> float:
        """Worst-case bus time of one cycle's command frames + control word(s), per bus,
        for the modes of the last command sent (a mode switch changes the frames from the
        next cycle on).  Cached per modes: it is read at every SYNC."""
        modes = self._sent_modes
        cached = self.__dict__.get("_reserve_of")
        if cached is not None and cached[0] == modes:
            return cached[1]
        worst = 0
        for n in self.links:
            bits = sum(f.worst_bits for f in self.plan.command_cycle_frames(n, modes))
            worst = max(worst, bits)
        self._reserve_of = (modes, worst / BITRATE_BPS)
        return worst / BITRATE_BPS

    @property
    def sent_modes(self) -> tuple[AmplifierMode, ...]:
        """The per-motor modes of the last command frames sent."""
        return self._sent_modes

    def begin_cycle(self) -> float:
        """Send SYNC on every bus; returns the time it was queued."""
        self._check_not_safe()
        t = self.clock()
        with self._lock:
            self._received.clear()
            self._complete.clear()
            self._cycle_open = True
            self._cycle_t = t
            self._deadline = t + self.config.period_s - self.command_reserve_s
        self.syncs_sent += 1
        for link in self.links.values():
            link.sync_tx_time = None
            link.sync_pending_since = t
            self._send(link, can.Message(arbitration_id=COB_SYNC, is_extended_id=False))
        return t

    @property
    def read_deadline(self) -> float:
        return self._deadline

    def _sync_time(self, link: _BusLink) -> float:
        return link.sync_tx_time if link.sync_tx_time is not None else \
            (link.sync_pending_since or 0.0)

    def _on_tpdo(self, link: _BusLink, cob: int, hit: tuple[int, TxPdo], msg: can.Message):
        index, tx = hit
        with self._lock:
            if not self._cycle_open or msg.timestamp <= self._sync_time(link) or \
                    msg.timestamp > self._deadline:
                return
            data = msg.data
            dlc, fmt, _ = self._tpdo_layout[cob]  # (enum properties are slow per frame)
            if len(data) < dlc:
                return  # a short TxPDO is no sample
            a, b, c = (struct.unpack_from(fmt, data) + (0,))[:3]
            if tx is TxPdo.TX1:
                self.velocity_rpm[index], self.position_qc[index] = a, b
            elif tx is TxPdo.TX2:
                self.velocity_rpm[index], self.current_ma[index], self.pot_mv[index] = a, b, c
            else:
                self.position_qc[index], self.current_ma[index], self.pot_mv[index] = a, b, c
            self._received[cob] = msg.timestamp
            if len(self._received) == len(self._expected):
                self._complete.set()

    def wait_samples(self, timeout_s: float) -> bool:
        """Real time: wait until every TxPDO of the cycle arrived (True) or timeout; the
        heartbeat goes on meanwhile (a long read window is a live master)."""
        period = self.config.heartbeat_producer_ms / 1000.0
        if period <= 0 or timeout_s <= period:
            return self._complete.wait(timeout_s)
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if self._complete.wait(max(0.0, min(left, period))):
                return True
            if left <= period:
                return False
            self.heartbeat()

    def heartbeat(self) -> None:
        """Heartbeat producer (CiA 301): the master's state (0x05 operational) on
        0x700 + master node ID on every bus, when a producer period has passed since the
        last one.  Called by the thread that runs the cycle, in its waits too."""
        period = self.config.heartbeat_producer_ms / 1000.0
        if self._heartbeat_t is None or period <= 0:
            return
        t = self.clock()
        if t - self._heartbeat_t < period:
            return
        self._heartbeat_t = t  # (two producers racing here send one extra heartbeat)
        self.heartbeats_sent += 1
        msg = can.Message(arbitration_id=COB_HEARTBEAT + self.config.master_node_id,
                          data=b"\x05", is_extended_id=False)
        for link in self.links.values():
            if not link.bus_off:
                self._send(link, msg)

    def end_cycle(self) -> CycleRecord:
        """Close the cycle's read window: account the samples and run the watchdog.
        Then give the controller the readings and call :meth:`send_commands`."""
        with self._lock:
            self._cycle_open = False
            fresh = np.zeros(N_MOTORS, dtype=bool)
            fresh[self._active] = True
            for cob, (index, _) in self._expected.items():
                if cob not in self._received:
                    fresh[index] = False
            record = CycleRecord(self.cycle_index, self._cycle_t, fresh)
            self.cycle_index += 1
            self._silent_cycles[self._active & ~fresh] += 1
            self._silent_cycles[fresh] = 0
        silent = np.flatnonzero(self._silent_cycles >= self.config.watchdog_cycles) \
            if self.config.watchdog_cycles else np.zeros(0, dtype=np.int64)
        if silent.size and not self.safe:
            m = MOTORS_BY_INDEX[int(silent[0])]
            names = ", ".join(f"{MOTORS_BY_INDEX[i].node_id:#04x}" for i in silent)
            self.enter_safe_state(DriverFault(
                FaultReason.DEVICE_SILENT, f"no TxPDO from node(s) {names} for "
                f"{self.config.watchdog_cycles} cycles (first: {m.name} on bus {m.can_bus}): "
                "unplugged, dead, or the PDO plan does not fit the cycle", m.can_bus,
                m.node_id, time_s=self.clock()))
        return record

    def disable_all(self) -> None:
        """Switch every amplifier's power stage off without a fault (control word "disable
        voltage", Table J.4): the driver keeps cycling (SYNC, TxPDOs, watchdog) and sends
        that control word instead of commands until :meth:`enable_all`.  A controller's
        orderly stop; :meth:`enter_safe_state` is the terminal version for faults."""
        self._check_not_safe()
        with self._lock:
            self.disabled = True
            self._have_command = False
        for link in self.links.values():
            self._send_controlword(link, int(Controlword.DISABLE_VOLTAGE))

    def enable_all(self) -> None:
        """After :meth:`disable_all`: control word "shutdown" now, "enable operation" with
        the next :meth:`send_commands` (device state machine, firmware spec 8.1); until a
        new set-point arrives the amplifiers hold the measured positions."""
        self._check_not_safe()
        if not self.disabled or self.estop is not None:
            return
        with self._lock:
            self.disabled = False
            self._have_command = False
        for link in self.links.values():
            self._send_controlword(link, int(Controlword.SHUTDOWN))

    def send_commands(self) -> None:
        """Send this cycle's command RxPDOs (J.1-J.3: the frames of the families in use) and
        control word(s) with the mode bytes (J.4, P1); while disabled (:meth:`disable_all`)
        only the "disable voltage" control word.  Every motor's set-point for its new mode
        goes out in this cycle's frames, before the control frame that switches the mode:
        no amplifier runs a mode on a stale set-point."""
        if self.safe:
            return
        if self.estop is not None:  # latched: quick stop, whatever was commanded
            for link in self.links.values():
                self._send_controlword(link, int(Controlword.QUICK_STOP))
            self.heartbeat()
            return
        if self.disabled:
            for link in self.links.values():
                self._send_controlword(link, int(Controlword.DISABLE_VOLTAGE))
            self.heartbeat()
            return
        with self._lock:
            if self._have_command:
                modes = self._command_modes
                pos = self._command_position.copy()
                vel = self._command_velocity.copy()
                cur = self._command_current_a.copy()
            else:  # hold the measured positions
                modes = self._hold_modes
                pos = np.array([joint_units(m.joint).position_rad(int(self.position_qc[k]))
                                for k, m in enumerate(MOTORS_BY_INDEX)])
                vel = np.zeros(N_MOTORS)
                cur = np.zeros(N_MOTORS)
            measured = self.position_qc.copy()
        if modes != self._sent_modes:
            self.mode_switches += 1
        self._sent_modes = modes
        frames = self.plan.command_frames if modes == self.plan.modes else \
            self.plan.command_frames_for(modes)
        profile = AmplifierMode.PROFILE_POSITION in modes
        for link in self.links.values():
            for frame in frames:
                if frame.bus != link.number:
                    continue
                payload = bytearray()
                for j in frame.joints:
                    payload += self._encode_slot(frame.family, j, modes, pos, vel, cur,
                                                 measured)
                self._send(link, can.Message(arbitration_id=frame.cob_id, data=bytes(payload),
                                             is_extended_id=False))
            if profile:
                self._send_controlword(link, int(Controlword.PP_SETPOINT_CLEARED))
                self._send_controlword(link, int(Controlword.PP_NEW_SETPOINT))
            else:
                self._send_controlword(link, int(Controlword.ENABLE_OPERATION))
        self.heartbeat()  # after the commands: it never delays a SYNC or a set-point

    def _encode_slot(self, family: AmplifierMode, j: Joint, modes, pos: np.ndarray,
                     vel: np.ndarray, cur: np.ndarray, measured_qc: np.ndarray) -> bytes:
        """One joint's bytes in a frame of ``family``: the set-point of the joint's motor(s)
        in that family (motor 1 first when both are; the mean current when both are in
        current mode, C8); a joint without a motor in the family gets a harmless value
        (measured position, 0 rpm, 0 mA) that its amplifiers store but do not use."""
        u = joint_units(j)
        motors = _MOTORS_OF_JOINT[j]
        mine = [k for k in motors if family_of(modes[k]) is family]
        if family is AmplifierMode.POSITION:
            if mine:
                return struct.pack("<i", u.position_qc(pos[mine[0]]))
            return struct.pack("<i", int(measured_qc[motors[0]]))
        if family is AmplifierMode.VELOCITY:
            return struct.pack("<i", u.velocity_rpm(vel[mine[0]]) if mine else 0)
        values = [0.0 if modes[k] is AmplifierMode.DISABLED else float(cur[k]) for k in mine]
        if len(values) > 1 and values[0] != values[1]:
            self.current_slot_conflicts += 1
        return struct.pack("<h", u.current_ma(float(np.mean(values))) if values else 0)

    def _send_controlword(self, link: _BusLink, cw: int) -> None:
        """Control word + the mode byte (0x6060) of every amplifier of the bus, node-ID
        order (P1): the amplifiers' RxPDO 4 maps the full length, so every control frame,
        also "disable voltage", carries the modes."""
        self._send(link, can.Message(arbitration_id=COB_CONTROLWORD, is_extended_id=False,
                                     data=self._control_payload(link.number, cw)))

    def _control_payload(self, bus: int, cw: int) -> bytes:
        modes = self._sent_modes
        return struct.pack("<H", cw) + bytes(
            (int(wire_mode(modes[k])) & 0xFF) for k in _BUS_MOTORS_BY_NODE[bus])

    def _send(self, link: _BusLink, msg: can.Message) -> bool:
        if link.bus_off:
            return False
        try:
            link.bus.send(msg)
            return True
        except can.CanError as exc:
            link.bus_off = True
            self.enter_safe_state(DriverFault(
                FaultReason.BUS_OFF, f"bus {link.number} cannot send ({exc}): bus-off or "
                "adapter lost", link.number, time_s=self.clock()))
            return False

    # ---- safe state --------------------------------------------------------------------
    def enter_safe_state(self, fault: DriverFault) -> None:
        """Disable every amplifier (control word 'disable voltage' on every bus that still
        sends) and record why.  Idempotent: later faults are recorded, not re-reported."""
        with self._lock:
            self.faults.append(fault)
            first = not self.safe
            self.safe = True
        log.error("EPOS driver safe state: %s", fault.detail)
        if not first:
            return
        for link in self.links.values():
            if not link.bus_off:
                self._send_controlword(link, int(Controlword.DISABLE_VOLTAGE))
        if self.on_fault is not None:
            self.on_fault(fault)

    def emergency_stop(self, reason: str) -> bool:
        """Quick stop every amplifier now: control word "quick stop" (0x0002, transition
        11: the amplifier decelerates at 0x6085, then switches its power stage off) on every
        bus, and in every later cycle instead of the commands; SYNC and readings go on, so
        the stop can be watched.  Latched for the life of the driver; logged and recorded in
        :attr:`faults` (reason ``emergency_stop``).  False if it was already latched."""
        with self._lock:
            if self.estop is not None:
                return False
            self.estop = reason
            self.estop_sync = self.syncs_sent
            fault = DriverFault(FaultReason.EMERGENCY_STOP, f"emergency stop: {reason}",
                                time_s=self.clock())
            self.faults.append(fault)
            self._have_command = False
        if not self.safe:  # in the safe state the power stages are off already
            for link in self.links.values():
                if not link.bus_off:
                    self._send_controlword(link, int(Controlword.QUICK_STOP))
        log.error("EPOS driver: %s", fault.detail)
        if self.on_fault is not None:
            self.on_fault(fault)
        return True

    def _check_not_safe(self) -> None:
        if self.safe:
            raise DeviceError(f"EPOS driver is in its safe state: {self.faults[0].detail}")

    def close(self) -> None:
        """Disable the amplifiers (control word 0 on every bus) and release the buses'
        listeners.  The nodes stay operational with their power stages off (nothing sends
        PDOs after this; an NMT "enter pre-operational" would only race the control word,
        which as a PDO a pre-operational node ignores, firmware specification 11.3).  The
        buses' ``shutdown()`` must let the frame out (a hub client drains its queue)."""
        self._end_startup_heartbeat()  # (configured, never started)
        for link in self.links.values():
            if not link.bus_off:
                try:
                    link.bus.send(can.Message(arbitration_id=COB_CONTROLWORD,
                                              is_extended_id=False,
                                              data=self._control_payload(link.number, 0)))
                except can.CanError:
                    pass  # a dead bus: nothing more can be said to its nodes
            if link.notifier is not None:
                link.notifier.stop(1.0)

    # ---- readings ----------------------------------------------------------------------
    def joint_readings(self) -> dict[str, np.ndarray]:
        """The newest readings in SI units: joint position (encoder) rad, velocity rad/s,
        absolute (potentiometer) rad per joint (from the joint's first motor, Table K.1),
        motor current A per motor; NaN where a joint is not driven."""
        pos = np.full(N_JOINTS, math.nan)
        vel = np.full(N_JOINTS, math.nan)
        absolute = np.full(N_JOINTS, math.nan)
        cur = np.full(N_MOTORS, math.nan)
        with self._lock:
            for m in self.motors:
                u = joint_units(m.joint)
                cur[m.index] = u.current_a(int(self.current_ma[m.index]))
                if m.unit == 1:
                    pos[m.joint.index] = u.position_rad(int(self.position_qc[m.index]))
                    vel[m.joint.index] = u.velocity_rad_s(int(self.velocity_rpm[m.index]))
                    absolute[m.joint.index] = pot_angle_of_mv(int(self.pot_mv[m.index]))
        return {"joint_position_rad": pos, "joint_velocity_rad_s": vel,
                "joint_absolute_rad": absolute, "motor_current_a": cur,
                "amplifier_fault": self.amplifier_fault.copy()}


_MOTORS_OF_JOINT = {j: [m.index for m in MOTORS_BY_INDEX if m.joint == j] for j in Joint}
_BUS_MOTORS_BY_NODE = {b: [m.index for m in sorted(MOTORS_BY_INDEX, key=lambda m: m.node_id)
                           if m.can_bus == b] for b in BUSES}


class _FnListener(can.Listener):
    def __init__(self, fn: Callable[[can.Message], None]):
        self.fn = fn

    def on_message_received(self, msg: can.Message) -> None:
        self.fn(msg)

    def stop(self) -> None:
        pass


__all__ = ["CycleRecord", "DriverConfig", "DriverFault", "EposDriver", "FaultReason",
           "SEED_POSITION_GAINS"]
