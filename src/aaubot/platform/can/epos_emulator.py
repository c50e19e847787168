"""Emulated maxon EPOS 70/10 amplifiers speaking CANopen (seed 3.4, 4.6, App. J).

One :class:`EposEmulator` per node: a ``canopen`` :class:`~canopen.LocalNode` built from the
maxon EDS answers SDO and NMT; on top of it this module adds what ``LocalNode`` does not do:

* SYNC (0x080) handling: in OPERATIONAL, every TxPDO with transmission type 1..240 is sent
  from its mapping (0x1800-0x1803, 0x1A00-0x1A03) every n-th SYNC (type 0xFE/0xFF
  event-driven PDOs are not emulated);
* RxPDOs: the COB-IDs and mappings in 0x1400-0x1403 / 0x1600-0x1603 are decoded into the
  objects they map; a PDO shorter than its mapping raises EMCY 0x8210 (PDO length error);
* the EPOS device state machine driven by the controlword (firmware spec 8.1, Table 3),
  the statusword it reports, and modes of operation 0x6060 (1 profile position, 3 profile
  velocity, -1 position, -2 velocity, -3 current; other modes are refused with SDO abort);
* the motor: every 1 ms (the EPOS regulator period, seed eq. 7.21) the amplifier's demand
  goes to a :class:`MotorBackend`, which returns position (qc), velocity (rpm), current (mA)
  and the potentiometer's 10-bit code;
* following error: in the position modes, |position demand - actual| > 0x6065 (default
  2000 qc, the seed's "2000 ticks", 7.5) trips the drive into FAULT with EMCY 0x8611;
* heartbeat consumer (0x1016, firmware spec 14.11): monitoring of a producer starts with its
  first heartbeat (COB-ID 0x700 + producer); when none arrived within the consumer time,
  the amplifier raises EMCY 0x8130 (CAN life guard error, 12.2.13) and disables its power
  stage (FAULT; see :meth:`EposEmulator.check_heartbeat` for the emulated reaction);
* NMT stop: a stopped node hears only NMT and heartbeats, so nothing could switch it off;
  it disables its power stage on entering STOPPED (our rule, deviation C12);
* quick stop (controlword bit 2 cleared, transition 11): the motor decelerates at the quick
  stop deceleration 0x6085 to standstill, then the power stage goes off (SWITCH ON
  DISABLED) -- what CiA 402 calls quick stop option code 2; the EPOS 70/10 has no object
  0x605A, and this is the reaction its firmware gives its own communication errors.

Time is taken from the timestamps of the received frames (the simulated bus's model time,
or the python-can clock on a ``virtual`` bus); the backend is advanced in whole 1 ms ticks.
"""

from __future__ import annotations

import logging
import math
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Protocol, runtime_checkable

import can
import canopen
from canopen.sdo import SdoAbortedError

from aaubot.platform.can.od import (
    COB_EMCY_BASE,
    COB_HEARTBEAT,
    COB_SYNC,
    EPOS_SAMPLE_PERIOD_S,
    ERROR_REGISTER_OF,
    PDO_COB_ID_INVALID,
    QUADCOUNTS_PER_TURN,
    DriveState,
    EmcyCode,
    Obj,
    Statusword,
    load_object_dictionary,
)
from aaubot.platform.can.units import pot_code_of_angle, pot_mv_of_code
from aaubot.robot.description import (
    MOTOR_FRICTION_COULOMB_NM,
    MOTOR_FRICTION_VISCOUS_NMS,
    MOTORS,
    default_description,
)
from aaubot.robot.joints import Joint
from aaubot.robotio.interface import AmplifierMode

log = logging.getLogger(__name__)

EMULATED_MODES = frozenset({AmplifierMode.PROFILE_POSITION, AmplifierMode.PROFILE_VELOCITY,
                            AmplifierMode.POSITION, AmplifierMode.VELOCITY,
                            AmplifierMode.CURRENT})
POSITION_MODES = frozenset({AmplifierMode.PROFILE_POSITION, AmplifierMode.POSITION})
ABORT_VALUE_RANGE = 0x06090030
ABORT_DEVICE_STATE = 0x08000022
EMULATED_SOFTWARE_VERSION = 0x2024  # 0x2003.1 (firmware 15.11: software version 2024h)
EMULATED_HARDWARE_VERSION = 0x6410  # 0x2003.2: EPOS 70/10 (firmware Table 86)
HOMING_MODE = 6  # 0x6060 value of the homing mode (firmware 9.3)
HOMING_ATTAINED = 1 << 12  # statusword bit 12 in homing mode (Table 13)
POSITION_REFERENCED = 1 << 15  # statusword bit 15: referenced to the home position
QUICK_STOP_SETTLE_TICKS = 50
"""Quick stop: ticks after the ramp reached 0 rpm before the power stage goes off even if
the motor still creeps (|speed| >= 1 rpm under load); the firmware says only "disables
after completion"."""


# ---- the motor backend interface -------------------------------------------------------

@dataclass(frozen=True)
class PositionRegulatorGains:
    """EPOS position regulator parameters 0x60FB.1-5 in EPOS units (seed Table 7.1):
    P, I, D gains and velocity / acceleration feed-forward factors."""

    kp: int = 100
    ki: int = 10
    kd: int = 200
    velocity_feedforward: int = 0  # K_omega, uA / (rad/s)
    acceleration_feedforward: int = 0  # K_alpha, uA / (rad/s^2)


@dataclass(frozen=True)
class VelocityRegulatorGains:
    """EPOS velocity regulator 0x60F9.1-2 (INTEGER16; the firmware gives no unit, "depend
    on hardware").  Our convention (deviation P3), motor side: P in mA per rad/s, I in mA
    per rad (i = P e + I integral(e) dt), so 0x60F9 = (400, 10000) is the velocity
    cascade's 0.4 A/(rad/s), 10 A/rad."""

    kp_ma_per_rad_s: int = 20  # the virtual robot's default 0.02 A/(rad/s) (V2)
    ki_ma_per_rad: int = 500  # 0.5 A/rad (V2)

    def __post_init__(self) -> None:
        for name in ("kp_ma_per_rad_s", "ki_ma_per_rad"):
            v = getattr(self, name)
            if not (isinstance(v, int) and 0 <= v <= 32767):
                raise ValueError(f"VelocityRegulatorGains.{name} = {v!r}: 0x60F9 takes an "
                                 "integer 0..32767")


@dataclass(frozen=True)
class AmplifierDemand:
    """What the amplifier asks of its motor for the next 1 ms tick.

    ``enabled``: power stage on (state OPERATION_ENABLED or QUICK_STOP_ACTIVE).  Only the
    demand of the active ``mode`` is meaningful: ``position_qc`` in the position modes
    (after the profile generator in mode 1), ``velocity_rpm`` in the velocity modes,
    ``current_ma`` in current mode.  ``velocity_feedforward_rpm`` is the demand's rate of
    change in the position modes (for the feed-forward terms)."""

    enabled: bool
    mode: AmplifierMode
    position_qc: float = 0.0
    velocity_rpm: float = 0.0
    current_ma: float = 0.0
    velocity_feedforward_rpm: float = 0.0
    gains: PositionRegulatorGains = PositionRegulatorGains()
    current_limit_ma: int = 10_000
    velocity_gains: VelocityRegulatorGains = VelocityRegulatorGains()


@dataclass(frozen=True)
class MotorSample:
    """The motor as the amplifier measures it at the end of a tick."""

    position_qc: int  # encoder, quadcounts (2048 pulses x 4 per motor turn)
    velocity_rpm: int  # motor speed
    current_ma: int  # motor current
    potentiometer_code: int  # joint potentiometer, 10-bit ADC code 0..1023


@runtime_checkable
class MotorBackend(Protocol):
    """The physics behind one amplifier.  Called once per 1 ms amplifier tick."""

    def step(self, demand: AmplifierDemand) -> MotorSample:
        """Apply ``demand`` for 1 ms and return the measured motor state."""
        ...


class SimpleMotorBackend:
    """A motor + gear + load inertia behind the EPOS regulator, for runs without the
    virtual robot.

    Mechanics (seed eq. 5.1 without inductance; friction of App. A.1):

        J dw/dt = K_T i - mu w - tau_c sgn(w),   J = J_m + J_load / G^2

    The regulator is the virtual robot's (:mod:`aaubot.sim.epos_regulator`, one kernel for
    every backend): in the position modes the amplifier's demand (after its own profile
    generator in mode 1) is the POSITION setting value with the demand's rate as velocity
    feed-forward, i.e. each 1 ms (seed Table 7.1, Fig. 7.11; our reading of the units)

        i_mA = KP/(k_SP k_s) e + KI/(k_SI k_s) sum(e) + KD/(k_SD k_s) (e - e_prev)
               + K_omega w_d / 1000,     e in qc,   k_SP = 4, k_SI = 32, k_SD = 1, k_s = 2,

    the velocity modes run the velocity PI with 0x60F9 (P3), and in current mode the
    current follows its demand within the tick (current loop much faster than 1 ms).
    Current is clipped at ``current_limit_ma`` (0x6410.2).  ``load_inertia_kg_m2`` is a
    guess (deviation C7).  The emulator trips the following error itself (0x6065), so
    the regulator's own window is off here.
    """

    K_SP, K_SI, K_SD, K_S = 4, 32, 1, 2
    SUBSTEPS = 2

    def __init__(self, joint: Joint, initial_angle_rad: float = 0.0,
                 load_inertia_kg_m2: float = 0.05):
        from aaubot.sim import epos_regulator as _R  # numba: only where a backend runs
        from aaubot.sim.epos_regulator import EposRegulator

        self._R = _R  # (its constants and kernel in the per-step methods below)

        spec = default_description().joint(joint)
        if spec.motor is None or spec.gear_ratio is None:
            raise ValueError(f"{joint.joint_name} has no motor")
        motor = MOTORS[spec.motor]
        self.joint = joint
        self.gear_ratio = spec.gear_ratio
        self.k_t = motor.torque_constant_nm_per_a
        self.inertia = motor.rotor_inertia_kg_m2 + load_inertia_kg_m2 / self.gear_ratio**2
        self.theta_m_rad = initial_angle_rad * self.gear_ratio
        self.omega_m_rad_s = 0.0
        self.current_a = 0.0
        self._qc_per_rad = QUADCOUNTS_PER_TURN / (2 * math.pi)
        self.regulator = EposRegulator(1)
        x = self.regulator.x
        x[_R.FEMAX, 0] = math.inf
        x[_R.ENC_SET, 0] = 1.0  # absolute motor angle: the encoder counts from 0 rad
        self._last_demand: AmplifierDemand | None = None
        self._last_sample: MotorSample | None = None
        self._settled = False

    @property
    def joint_angle_rad(self) -> float:
        return self.theta_m_rad / self.gear_ratio

    def _load_demand(self, demand: AmplifierDemand) -> None:
        """The demand as the regulator's mode, set-point, gains and limit."""
        _R = self._R
        x = self.regulator.x
        if not demand.enabled:
            mode = AmplifierMode.DISABLED
        elif demand.mode in POSITION_MODES:
            mode = AmplifierMode.POSITION
        elif demand.mode in (AmplifierMode.VELOCITY, AmplifierMode.PROFILE_VELOCITY):
            mode = AmplifierMode.VELOCITY
        else:
            mode = AmplifierMode.CURRENT
        if x[_R.MODE, 0] != float(mode):
            x[_R.MODE, 0] = float(mode)
            x[_R.NEEDS_INIT, 0] = 1.0
        g = demand.gains
        x[_R.KP, 0] = g.kp / (self.K_SP * self.K_S)
        x[_R.KI, 0] = g.ki / (self.K_SI * self.K_S)
        x[_R.KD, 0] = g.kd / (self.K_SD * self.K_S)
        x[_R.KW, 0] = g.velocity_feedforward / 1000.0
        x[_R.KA, 0] = g.acceleration_feedforward / 1000.0
        x[_R.ILIM, 0] = demand.current_limit_ma / 1000.0
        v = demand.velocity_gains
        x[_R.VKP, 0] = v.kp_ma_per_rad_s / 1000.0
        x[_R.VKI, 0] = v.ki_ma_per_rad / 1000.0
        x[_R.POS_SET, 0] = x[_R.TT, 0] = round(demand.position_qc)
        x[_R.FF_V, 0] = demand.velocity_feedforward_rpm * 2 * math.pi / 60.0
        x[_R.FF_A, 0] = 0.0
        x[_R.VEL_SET, 0] = x[_R.RT, 0] = demand.velocity_rpm * 2 * math.pi / 60.0
        x[_R.CUR_SET, 0] = demand.current_ma / 1000.0

    @property
    def settled(self) -> bool:
        """True when the next :meth:`step` under the last demand (the same object) returns
        the last sample and changes nothing: the emulator may skip such ticks."""
        return self._settled

    def step(self, demand: AmplifierDemand) -> MotorSample:
        _R = self._R
        if demand is self._last_demand and self._settled:
            return self._last_sample  # at rest under an unchanged demand: nothing moves
        if demand is not self._last_demand:
            self._load_demand(demand)
        e_prev = self.regulator.x[_R.PREV_E, 0]
        i_a = _R._cycle(self.regulator.x, 0, EPOS_SAMPLE_PERIOD_S, self.theta_m_rad,
                        self.omega_m_rad_s)
        self.current_a = i_a
        dt = EPOS_SAMPLE_PERIOD_S / self.SUBSTEPS
        tau_m = self.k_t * self.current_a
        for _ in range(self.SUBSTEPS):
            w = self.omega_m_rad_s
            tau = tau_m - MOTOR_FRICTION_VISCOUS_NMS * w
            if w == 0.0 and abs(tau) <= MOTOR_FRICTION_COULOMB_NM:
                continue  # stiction holds
            direction = w if w != 0.0 else tau
            w_new = w + dt * (tau - math.copysign(MOTOR_FRICTION_COULOMB_NM, direction)) \
                / self.inertia
            if w != 0.0 and w_new * w < 0.0:
                w_new = 0.0  # friction stops the motor within the substep
            self.omega_m_rad_s = w_new
            self.theta_m_rad += dt * w_new
        sample = MotorSample(
            position_qc=int(round(self.theta_m_rad * self._qc_per_rad)),
            velocity_rpm=int(round(self.omega_m_rad_s * 60.0 / (2 * math.pi))),
            current_ma=int(round(1e3 * i_a)),
            potentiometer_code=pot_code_of_angle(self.joint_angle_rad))
        # Settled: stiction holds, and the regulator's output cannot change (no error, or
        # the power stage is off).  Then the next tick under the same demand is identical.
        x = self.regulator.x
        error_free = not demand.enabled or demand.mode not in POSITION_MODES or \
            (x[_R.FOLLOW_E, 0] == 0.0 and e_prev == 0.0
             and round(demand.position_qc) == sample.position_qc)
        self._settled = self.omega_m_rad_s == 0.0 and error_free and \
            abs(tau_m) <= MOTOR_FRICTION_COULOMB_NM and \
            demand.mode is not AmplifierMode.VELOCITY and \
            demand.mode is not AmplifierMode.PROFILE_VELOCITY
        self._last_demand = demand
        self._last_sample = sample
        return sample


# ---- the emulated amplifier ------------------------------------------------------------

_FMT = {1: "B", 2: "b", 3: "h", 4: "i", 5: "B", 6: "H", 7: "I"}  # CANopen type -> struct
_HOT_RX_OBJECTS = frozenset(int(o) for o in (
    Obj.CONTROLWORD, Obj.MODES_OF_OPERATION, Obj.POSITION_MODE_SETTING,
    Obj.VELOCITY_MODE_SETTING, Obj.CURRENT_MODE_SETTING, Obj.TARGET_POSITION,
    Obj.TARGET_VELOCITY, Obj.HOMING_METHOD, Obj.HOMING_CURRENT_THRESHOLD, Obj.HOME_POSITION))
"""Objects the cyclic RxPDOs carry (set-points, control word, mode byte, fillers): written
by the RxPDO fast path straight into the node's data store and :meth:`EposEmulator._on_write`
(what ``LocalNode.set_data`` would do for them), skipped when the bytes are unchanged and
the write has no effect then (every one but the control word, whose edges matter)."""
_LIVE_SETTING = {int(Obj.MODES_OF_OPERATION): "mode",
                 int(Obj.POSITION_MODE_SETTING): "_position_setting_qc",
                 int(Obj.VELOCITY_MODE_SETTING): "_velocity_setting_rpm",
                 int(Obj.CURRENT_MODE_SETTING): "_current_setting_ma",
                 int(Obj.TARGET_POSITION): "_target_position_qc",
                 int(Obj.TARGET_VELOCITY): "_target_velocity_rpm"}
"""Hot objects whose write only sets this attribute (an equal value: no effect)."""
_CONTROLWORD = int(Obj.CONTROLWORD)
_NOT_AT_REST_MODES = frozenset({AmplifierMode.PROFILE_POSITION,
                                AmplifierMode.PROFILE_VELOCITY})


@dataclass
class _PdoRuntime:
    cob_id: int
    transmission_type: int
    entries: list[tuple[int, int, int]]
    struct_fmt: str
    length: int
    getters: list[Callable[[], int]] = field(default_factory=list)
    variables: list = field(default_factory=list)
    slots: list[tuple] = field(default_factory=list)  # RxPDO: (index, sub, var, lo, hi, hot)


@dataclass
class EmulatorStats:
    syncs: int = 0
    tpdos_sent: int = 0
    tpdos_overwritten: int = 0
    rpdos: int = 0
    emcy_sent: list[int] = field(default_factory=list)
    heartbeats: int = 0
    heartbeat_timeouts: int = 0
    heartbeat_disables: int = 0  # timeouts that found the power stage on
    quick_stop_sync: int | None = None  # SYNCs seen when the first quick stop began


class EposEmulator:
    """One emulated EPOS 70/10 on a ``canopen`` network."""

    def __init__(self, node_id: int, backend: MotorBackend,
                 sync_response_delay_s: float = 0.0,
                 clock: Callable[[], float] | None = None):
        """``clock``: the amplifier's own time (s) for its heartbeat consumer; default
        ``time.monotonic`` (the regulator ticks run on the frames' timestamps instead)."""
        if not isinstance(backend, MotorBackend):
            raise TypeError("backend must implement MotorBackend.step(demand)")
        self.node_id = node_id
        self.backend = backend
        self.sync_response_delay_s = sync_response_delay_s
        self.node = canopen.LocalNode(node_id, load_object_dictionary(node_id))
        self.node.add_read_callback(self._on_read)
        self.node.add_write_callback(self._on_write)
        self.network: canopen.Network | None = None
        self._submit_replacing: Callable[[can.Message, float], bool] | None = None
        self.stats = EmulatorStats()
        self.clock = clock or time.monotonic
        self._consumers: dict[int, float] = {}  # producer node ID -> consumer time (s)
        self._hb_last: dict[int, float] = {}  # producer -> last heartbeat (self.clock)
        self._getters = self._live_getters()
        self._reset_application()

    # ---- lifecycle ---------------------------------------------------------------------
    def _reset_application(self) -> None:
        self.node.data_store.clear()
        self._cache: dict[tuple[int, int], int] = {}
        self.state = DriveState.SWITCH_ON_DISABLED
        self.mode = AmplifierMode.PROFILE_POSITION  # 0x6060 default 1 (EDS)
        self.gains = PositionRegulatorGains(150, 10, 200, 0, 0)  # EDS defaults of 0x60FB
        self.velocity_gains = VelocityRegulatorGains()  # 0x60F9 (EDS: no default; P3)
        self.mode_changes = 0
        self._controlword = 0
        self._fault_code = EmcyCode.NO_ERROR
        self._error_register = 0
        self._sample = MotorSample(0, 0, 0, pot_code_of_angle(0.0))
        self._position_setting_qc = 0
        self._velocity_setting_rpm = 0
        self._current_setting_ma = 0
        self._target_position_qc = 0
        self._target_velocity_rpm = 0
        self._demand_qc = 0.0
        self._demand_rate_rpm = 0.0
        self._profile_velocity_rpm = 0.0
        self._setpoint_ack = False
        self._following_error_qc = 0.0
        self._t0: float | None = None
        self._ticks = 0
        self._rx: dict[int, _PdoRuntime] = {}
        self._tx: list[_PdoRuntime] = []
        self._sync_count = 0
        self._demand_key: tuple | None = None
        self._demand: AmplifierDemand | None = None
        self._quick_stop_rpm = 0.0
        self._quick_stop_settle = 0
        self._rest: tuple | None = None  # at a fixed point of the tick: its inputs
        self._homing_mode = False  # 0x6060 = 6 (homing mode, firmware 9.3)
        self._homing_attained = False
        self.home_shift_qc = 0  # position actual = encoder counter + shift (homing)
        self._configure_consumers()

    def attach(self, network: canopen.Network,
               submit_replacing: Callable[[can.Message, float], bool] | None = None) -> None:
        """Join ``network``; boot (boot-up message) into PRE-OPERATIONAL."""
        self.network = network
        self._submit_replacing = submit_replacing
        network.add_node(self.node)
        network.subscribe(COB_SYNC, self._on_sync)
        network.subscribe(0, self._on_nmt)
        self._configure_consumers()
        self.node.nmt.send_command(0x81)  # INITIALISING: sends the boot-up frame
        self.node.nmt.send_command(0x80)  # PRE-OPERATIONAL

    def detach(self) -> None:
        """Unplug: stop answering and sending anything (a device lost mid-run)."""
        if self.network is None:
            return
        net = self.network
        for cob in list(self._rx):
            net.unsubscribe(cob, self._on_rpdo)
        net.unsubscribe(COB_SYNC, self._on_sync)
        net.unsubscribe(0, self._on_nmt)
        for producer in self._consumers:
            net.unsubscribe(COB_HEARTBEAT + producer, self._on_heartbeat)
        self._hb_last = {}
        self.node.remove_network()
        net.nodes.pop(self.node_id, None)
        self._rx.clear()
        self.network = None

    @property
    def nmt_state(self) -> str:
        return self.node.nmt.state

    @property
    def statusword(self) -> int:
        sw = int(self.state)
        if self._following_error_tripped():
            sw |= Statusword.FOLLOWING_ERROR
        if self._setpoint_ack:
            sw |= Statusword.SETPOINT_ACK
        if self._homing_mode and self._homing_attained:
            sw |= HOMING_ATTAINED
        if self.home_shift_qc or self._homing_attained:
            sw |= POSITION_REFERENCED
        if self.mode in POSITION_MODES and abs(self._target_position_qc - self._sample.
                                               position_qc) <= 10 \
                and self.state == DriveState.OPERATION_ENABLED:
            sw |= Statusword.TARGET_REACHED
        return sw

    def _following_error_tripped(self) -> bool:
        return self._fault_code == EmcyCode.FOLLOWING_ERROR

    @property
    def enabled(self) -> bool:
        return self.state in (DriveState.OPERATION_ENABLED, DriveState.QUICK_STOP_ACTIVE)

    @property
    def sample(self) -> MotorSample:
        return self._sample

    # ---- object access -----------------------------------------------------------------
    def _stored(self, index: int, sub: int = 0) -> int:
        """A configuration value (written by SDO/PDO, else the EDS default), cached."""
        key = (index, sub)
        value = self._cache.get(key)
        if value is not None:
            return value
        od = self.node.object_dictionary[index]
        var = od if isinstance(od, canopen.objectdictionary.ODVariable) else od[sub]
        raw = self.node.data_store.get(index, {}).get(sub)
        if raw is None:
            value = int(var.default) if var.default is not None else 0
        else:
            value = int(var.decode_raw(raw))
        self._cache[key] = value
        return value

    def _live_getters(self) -> dict[tuple[int, int], Callable[[], int]]:
        """Objects whose value is the amplifier's live state, not a stored parameter."""
        return {
            (int(Obj.STATUSWORD), 0): lambda: self.statusword,
            (int(Obj.CONTROLWORD), 0): lambda: self._controlword,
            (int(Obj.MODES_OF_OPERATION), 0): lambda: HOMING_MODE if self._homing_mode
            else int(self.mode),
            (int(Obj.MODES_OF_OPERATION_DISPLAY), 0): lambda: HOMING_MODE if self._homing_mode
            else int(self.mode),
            (int(Obj.POSITION_ACTUAL), 0): lambda: self._sample.position_qc,
            (int(Obj.VELOCITY_ACTUAL), 0): lambda: self._sample.velocity_rpm,
            (int(Obj.CURRENT_ACTUAL), 0): lambda: self._sample.current_ma,
            (int(Obj.ANALOG_INPUTS), 1): self._analog_input_1_mv,
            (int(Obj.ANALOG_INPUTS), 2): lambda: 0,
            (int(Obj.POSITION_DEMAND), 0): lambda: int(round(self._demand_qc)),
            (int(Obj.FOLLOWING_ERROR_ACTUAL), 0): lambda: max(-32768, min(32767, int(round(
                self._following_error_qc)))),
            (int(Obj.ERROR_REGISTER), 0): lambda: self._error_register,
            # identity (0x1018.2-4, left empty by the EDS) and versions (0x2003.1-2,
            # firmware 14.35: hardware 0x641x = EPOS 70/10); the emulator's own values
            (0x1018, 2): lambda: EMULATED_HARDWARE_VERSION,
            (0x1018, 3): lambda: EMULATED_SOFTWARE_VERSION << 16,
            (0x1018, 4): lambda: 0x00080000 + self.node_id,
            (0x2003, 1): lambda: EMULATED_SOFTWARE_VERSION,
            (0x2003, 2): lambda: EMULATED_HARDWARE_VERSION,
        }

    def _analog_input_1_mv(self) -> int:
        """0x207C.1: the potentiometer; a backend with ``read_potentiometer_code()`` (the
        emulated robot's power-up model) draws a fresh reading per SDO read."""
        read = getattr(self.backend, "read_potentiometer_code", None)
        code = self._sample.potentiometer_code if read is None else read()
        return pot_mv_of_code(code)

    def _home_actual_position(self) -> None:
        """Homing method 35 (firmware 9.3.12): the present position becomes the Home
        position 0x2081; the demands move with it (the motor does not)."""
        home = self._stored(int(Obj.HOME_POSITION))
        delta = home - self._sample.position_qc
        self.home_shift_qc += delta
        self._sample = replace(self._sample, position_qc=home)
        self._demand_qc += delta
        self._position_setting_qc += delta
        self._target_position_qc += delta
        self._homing_attained = True

    def _getter(self, index: int, sub: int) -> Callable[[], int]:
        live = self._getters.get((index, sub))
        return live if live is not None else (lambda: self._stored(index, sub))

    def _on_read(self, index: int, subindex: int, od) -> int | None:
        live = self._getters.get((index, subindex))
        return None if live is None else live()

    def _on_write(self, index: int, subindex: int, od, data: bytes) -> None:
        value = od.decode_raw(data)
        self._cache.pop((index, subindex), None)
        if index not in _HOT_RX_OBJECTS:
            self._rest = None  # a parameter the rest key does not cover
        if 0x1400 <= index <= 0x1403 or 0x1600 <= index <= 0x1603 or \
                0x1800 <= index <= 0x1803 or 0x1A00 <= index <= 0x1A03:
            if self.nmt_state == "OPERATIONAL":
                raise SdoAbortedError(ABORT_DEVICE_STATE)
        elif index == Obj.CONSUMER_HEARTBEAT and subindex in (1, 2):
            self._configure_consumers({subindex: int(value)})  # stored after this callback
        elif index == Obj.CONTROLWORD:
            self._apply_controlword(int(value))
        elif index == Obj.MODES_OF_OPERATION and int(value) == HOMING_MODE:
            self._homing_mode = True  # the regulator holds; method 35 only (9.3.12)
            self._homing_attained = False
        elif index == Obj.MODES_OF_OPERATION:
            self._homing_mode = False
            try:
                mode = AmplifierMode(int(value))
            except ValueError:
                raise SdoAbortedError(ABORT_VALUE_RANGE) from None
            if mode not in EMULATED_MODES:
                raise SdoAbortedError(ABORT_VALUE_RANGE)
            if mode != self.mode:  # the mode byte re-asserts the mode every cycle (P1)
                self.mode = mode
                self.mode_changes += 1
                self._demand_qc = float(self._sample.position_qc)
                self._profile_velocity_rpm = 0.0
        elif index == Obj.VELOCITY_CONTROL_PARAMETER and subindex in (1, 2):
            name = ("kp_ma_per_rad_s", "ki_ma_per_rad")[subindex - 1]
            self.velocity_gains = replace(self.velocity_gains, **{name: int(value)})
        elif index == Obj.POSITION_CONTROL_PARAMETER and 1 <= subindex <= 5:
            name = ("kp", "ki", "kd", "velocity_feedforward", "acceleration_feedforward")
            self.gains = replace(self.gains, **{name[subindex - 1]: int(value)})
        elif index == Obj.POSITION_MODE_SETTING:
            self._position_setting_qc = int(value)
        elif index == Obj.VELOCITY_MODE_SETTING:
            self._velocity_setting_rpm = int(value)
        elif index == Obj.CURRENT_MODE_SETTING:
            self._current_setting_ma = int(value)
        elif index == Obj.TARGET_POSITION:
            self._target_position_qc = int(value)
        elif index == Obj.TARGET_VELOCITY:
            self._target_velocity_rpm = int(value)

    # ---- device state machine (firmware spec 8.1, Tables 2-3) --------------------------
    def _apply_controlword(self, cw: int) -> None:
        prev = self._controlword
        self._controlword = cw
        s = self.state
        D = DriveState
        if s == D.FAULT:
            if cw & 0x80 and not prev & 0x80:  # fault reset, rising edge (transition 15)
                self._fault_code = EmcyCode.NO_ERROR
                self._error_register = 0
                self.state = D.SWITCH_ON_DISABLED
            return
        if not cw & 0x02:  # disable voltage (7, 9, 10, 12)
            self.state = D.SWITCH_ON_DISABLED
        elif not cw & 0x04:  # quick stop (7, 10, 11)
            if s == D.OPERATION_ENABLED:  # 11: set up the quick-stop profile
                self._quick_stop_rpm = float(self._sample.velocity_rpm)
                self._quick_stop_settle = 0
                if self.stats.quick_stop_sync is None:
                    self.stats.quick_stop_sync = self.stats.syncs
                self.state = D.QUICK_STOP_ACTIVE
            elif s != D.QUICK_STOP_ACTIVE:
                self.state = D.SWITCH_ON_DISABLED
        elif not cw & 0x01:  # shutdown (2, 6, 8)
            if s in (D.SWITCH_ON_DISABLED, D.SWITCHED_ON, D.OPERATION_ENABLED):
                self.state = D.READY_TO_SWITCH_ON
        elif not cw & 0x08:  # switch on (3) / disable operation (5)
            if s in (D.READY_TO_SWITCH_ON, D.OPERATION_ENABLED):
                self.state = D.SWITCHED_ON
        else:  # enable operation (4, 16; 3+4 from READY_TO_SWITCH_ON)
            if s in (D.READY_TO_SWITCH_ON, D.SWITCHED_ON, D.QUICK_STOP_ACTIVE):
                if not self.enabled:  # the demand starts where the motor is
                    self._demand_qc = float(self._sample.position_qc)
                    self._position_setting_qc = self._sample.position_qc
                    self._target_position_qc = self._sample.position_qc
                self.state = D.OPERATION_ENABLED
        if self._homing_mode and self.state == D.OPERATION_ENABLED and cw & 0x10 \
                and not prev & 0x10:  # homing operation start (Table 11)
            if self._stored(int(Obj.HOMING_METHOD)) != 35:
                raise SdoAbortedError(ABORT_VALUE_RANGE)  # only method 35 is emulated
            self._home_actual_position()
            return
        if self.mode == AmplifierMode.PROFILE_POSITION and self.enabled:
            if cw & 0x10 and not prev & 0x10:  # new set-point (Table 6)
                self._setpoint_ack = True
            elif not cw & 0x10:
                self._setpoint_ack = False

    def fault(self, code: EmcyCode) -> None:
        """Enter FAULT (power stage off) and send the emergency frame (firmware 12.1; a
        STOPPED node sends none, 11.3.5)."""
        if self.state == DriveState.FAULT and self._fault_code == code:
            return
        self._fault_code = code
        self._error_register |= ERROR_REGISTER_OF.get(code, 0x01)
        sends = self.network is not None and self.nmt_state != "STOPPED"
        if sends:  # counted before the state changes: whoever sees FAULT sees the EMCY count
            self.stats.emcy_sent.append(int(code))
        self.state = DriveState.FAULT
        if sends:
            data = struct.pack("<HB5x", int(code), self._error_register)
            self.network.send_message(COB_EMCY_BASE + self.node_id, data)

    # ---- NMT ---------------------------------------------------------------------------
    def _on_nmt(self, can_id: int, data: bytes, timestamp: float) -> None:
        if len(data) < 2 or data[1] not in (0, self.node_id):
            return
        cmd = data[0]
        if cmd == 0x01:
            self._build_pdos()
        elif cmd == 0x02:  # stop: no PDO, no SDO can reach the node any more -> power off
            self._drop_rx_pdos()
            if self.state != DriveState.FAULT:
                self.state = DriveState.SWITCH_ON_DISABLED
        elif cmd == 0x80:
            self._drop_rx_pdos()
        elif cmd == 0x81:  # reset node: application reset, boot-up, pre-operational
            self._drop_rx_pdos()
            self._reset_application()
            self.node.nmt.send_command(0x81)
            self.node.nmt.send_command(0x80)
        elif cmd == 0x82:
            self._drop_rx_pdos()
            self.node.nmt.send_command(0x80)

    # ---- heartbeat consumer (0x1016, firmware spec 14.11) ------------------------------
    def _configure_consumers(self, written: dict[int, int] | None = None) -> None:
        """(Re)read 0x1016.1-2: producer node ID (bits 16-23) and consumer time (ms, bits
        0-15); a zero time or node ID leaves the entry unused.  Monitoring of a producer
        starts with its next heartbeat."""
        net = self.network
        if net is not None:
            for producer in self._consumers:
                net.unsubscribe(COB_HEARTBEAT + producer, self._on_heartbeat)
        consumers: dict[int, float] = {}
        for sub in (1, 2):
            word = (written or {}).get(sub)
            if word is None:
                word = self._stored(int(Obj.CONSUMER_HEARTBEAT), sub)
            producer, ms = (word >> 16) & 0xFF, word & 0xFFFF
            if ms and 1 <= producer <= 127:
                consumers[producer] = ms / 1000.0
        self._consumers = consumers
        self._hb_last = {}
        if net is not None:
            for producer in consumers:
                net.subscribe(COB_HEARTBEAT + producer, self._on_heartbeat)

    def _on_heartbeat(self, can_id: int, data: bytes, timestamp: float) -> None:
        producer = can_id - COB_HEARTBEAT
        if producer in self._consumers:
            self._hb_last[producer] = self.clock()
            self.stats.heartbeats += 1

    @property
    def heartbeat_consumer_s(self) -> dict[int, float]:
        """Producer node ID -> consumer time (s) as commissioned in 0x1016."""
        return dict(self._consumers)

    def check_heartbeat(self, now: float | None = None) -> bool:
        """The consumer's timer: True (and the communication-error reaction) when a
        monitored producer's heartbeat is overdue at ``now`` (``self.clock()``).

        The reaction of the firmware (12.2.13) is a quick stop, then disable; the emulated
        motor is clocked by the bus traffic (SYNC and RxPDO timestamps), which stops with
        the master, so the emulator disables at once (FAULT, EMCY 0x8130).  Monitoring
        restarts with the producer's next heartbeat; the FAULT needs a fault reset."""
        if not self._hb_last or self.network is None:
            return False
        now = self.clock() if now is None else now
        for producer, last in list(self._hb_last.items()):
            if now - last > self._consumers[producer]:
                del self._hb_last[producer]
                self.stats.heartbeat_timeouts += 1
                self.stats.heartbeat_disables += int(self.enabled)
                log.warning("EPOS %#04x: no heartbeat from node %#04x for %.0f ms: "
                            "power stage off", self.node_id, producer, (now - last) * 1e3)
                self.fault(EmcyCode.CAN_LIFE_GUARD)
                return True
        return False

    def _mapping(self, comm: int, mapping: int) -> _PdoRuntime | None:
        cob = self._stored(comm, 1)
        if cob & PDO_COB_ID_INVALID:
            return None
        n = self._stored(mapping, 0)
        entries = []
        variables = []
        slots = []
        fmt = "<"
        for sub in range(1, n + 1):
            word = self._stored(mapping, sub)
            index, subindex, bits = word >> 16, (word >> 8) & 0xFF, word & 0xFF
            od = self.node.object_dictionary[index]
            var = od if isinstance(od, canopen.objectdictionary.ODVariable) else od[subindex]
            entries.append((index, subindex, bits))
            lo = struct.calcsize(fmt)
            fmt += _FMT[var.data_type]
            variables.append(var)
            slots.append((index, subindex, var, lo, struct.calcsize(fmt),
                          index in _HOT_RX_OBJECTS, _LIVE_SETTING.get(index)))
        return _PdoRuntime(cob & 0x7FF, self._stored(comm, 2), entries, fmt,
                           struct.calcsize(fmt), [self._getter(i, s) for i, s, _ in entries],
                           variables, slots)

    def _build_pdos(self) -> None:
        self._drop_rx_pdos()
        for k in range(4):
            rx = self._mapping(int(Obj.RXPDO1_COMM) + k, int(Obj.RXPDO1_MAP) + k)
            if rx is not None and rx.entries:
                self._rx[rx.cob_id] = rx
                if self.network is not None:
                    self.network.subscribe(rx.cob_id, self._on_rpdo)
        self._tx = []
        for k in range(4):
            tx = self._mapping(int(Obj.TXPDO1_COMM) + k, int(Obj.TXPDO1_MAP) + k)
            if tx is not None and tx.entries:
                self._tx.append(tx)
        self._sync_count = 0

    def _drop_rx_pdos(self) -> None:
        if self.network is not None:
            for cob in self._rx:
                self.network.unsubscribe(cob, self._on_rpdo)
        self._rx = {}
        self._tx = []

    # ---- cyclic traffic ----------------------------------------------------------------
    def _on_rpdo(self, can_id: int, data: bytes, timestamp: float) -> None:
        if self.nmt_state != "OPERATIONAL":
            return
        pdo = self._rx.get(can_id)
        if pdo is None:
            return
        self.advance_to(timestamp)
        self.stats.rpdos += 1
        if len(data) < pdo.length:
            self.fault(EmcyCode.CAN_PDO_LENGTH)
            return
        values = struct.unpack_from(pdo.struct_fmt, data)
        store = self.node.data_store
        for (index, subindex, var, lo, hi, hot, live), value in zip(pdo.slots, values,
                                                                    strict=True):
            try:
                if not hot:
                    self.node.set_data(index, subindex, var.encode_raw(value))
                    continue
                # Fast path (what set_data does for these objects, without its lookups):
                # the callback, then the bytes into the data store that SDO reads see.
                raw = bytes(data[lo:hi])
                d = store.get(index)
                if d is None:
                    d = store[index] = {}
                if d.get(subindex) == raw and index != _CONTROLWORD and \
                        (live is None or getattr(self, live) == value):
                    continue  # unchanged: the write would change nothing
                self._on_write(index, subindex, var, raw)
                d[subindex] = raw
            except SdoAbortedError:
                self.fault(EmcyCode.GENERIC)
                return

    def _on_sync(self, can_id: int, data: bytes, timestamp: float) -> None:
        if self.nmt_state != "OPERATIONAL":
            return
        self.advance_to(timestamp)
        self.stats.syncs += 1
        self._sync_count += 1
        for pdo in self._tx:
            if not 1 <= pdo.transmission_type <= 240 or \
                    self._sync_count % pdo.transmission_type:
                continue
            payload = struct.pack(pdo.struct_fmt, *[get() for get in pdo.getters])
            self.stats.tpdos_sent += 1
            if self._submit_replacing is not None:
                msg = can.Message(arbitration_id=pdo.cob_id, data=payload, is_extended_id=False)
                if self._submit_replacing(msg, self.sync_response_delay_s):
                    self.stats.tpdos_overwritten += 1
            elif self.network is not None:
                self.network.send_message(pdo.cob_id, payload)

    # ---- the 1 ms amplifier tick -------------------------------------------------------
    def advance_to(self, t_s: float) -> None:
        """Run the regulator ticks due up to time ``t_s`` (seconds, bus clock)."""
        if self._t0 is None:
            self._t0 = t_s
            return
        due = int((t_s - self._t0) / EPOS_SAMPLE_PERIOD_S) - self._ticks
        if due <= 0:
            return
        self._ticks += due
        if self._rest is not None and self._rest == self._rest_key():
            return  # at a fixed point: every due tick would repeat the last one exactly
        if not self.enabled and self._sample.velocity_rpm == 0 and due > 2:
            due = 2  # a disabled motor at rest: skip to the last two ticks
        for _ in range(due):
            self._tick()
            if self._rest is not None:
                return  # the remaining ticks repeat this one

    def _rest_key(self) -> tuple:
        """The inputs of a tick besides the stored parameters (whose writes end a rest)."""
        return (self.state, self.mode, self._controlword, self._position_setting_qc,
                self._velocity_setting_rpm, self._current_setting_ma,
                self._target_position_qc, self._target_velocity_rpm, self.gains,
                self.velocity_gains, self._setpoint_ack, self._fault_code,
                self._homing_mode, self.home_shift_qc)

    def _tick(self) -> None:
        mode = self.mode
        enabled = self.enabled
        lo = self._stored(int(Obj.SOFTWARE_POSITION_LIMIT), 1)
        hi = self._stored(int(Obj.SOFTWARE_POSITION_LIMIT), 2)
        prev_demand = self._demand_qc
        velocity = 0.0
        if self.state == DriveState.QUICK_STOP_ACTIVE:
            # quick-stop profile: the speed ramps to 0 at 0x6085 (velocity regulator), then
            # the power stage goes off (option code 2, see the module docstring)
            step = float(self._stored(int(Obj.QUICKSTOP_DECELERATION))) * EPOS_SAMPLE_PERIOD_S
            v = self._quick_stop_rpm
            self._quick_stop_rpm = v - math.copysign(min(abs(v), step), v) if v else 0.0
            mode, velocity = AmplifierMode.VELOCITY, self._quick_stop_rpm
            self._demand_qc = float(self._sample.position_qc)
            if self._quick_stop_rpm == 0.0:
                self._quick_stop_settle += 1
                if self._sample.velocity_rpm == 0 or \
                        self._quick_stop_settle > QUICK_STOP_SETTLE_TICKS:
                    self.state = DriveState.SWITCH_ON_DISABLED
                    enabled = False
        elif mode == AmplifierMode.POSITION:
            self._demand_qc = float(min(max(self._position_setting_qc, lo), hi))
        elif mode == AmplifierMode.PROFILE_POSITION:
            self._profile_step(float(min(max(self._target_position_qc, lo), hi)))
        elif mode == AmplifierMode.VELOCITY:
            velocity = float(self._velocity_setting_rpm)
        elif mode == AmplifierMode.PROFILE_VELOCITY:
            velocity = self._ramp_velocity(float(self._target_velocity_rpm))
        rate_rpm = (self._demand_qc - prev_demand) / EPOS_SAMPLE_PERIOD_S * 60.0 \
            / QUADCOUNTS_PER_TURN
        limit = self._stored(int(Obj.MOTOR_DATA), 2) or 10_000
        key = (enabled, mode, self._demand_qc, velocity, self._current_setting_ma, rate_rpm,
               self.gains, limit, self.velocity_gains)
        unchanged = key == self._demand_key
        if not unchanged:  # an unchanged demand is passed as the same object
            self._demand_key = key
            self._demand = AmplifierDemand(
                enabled=enabled, mode=mode, position_qc=self._demand_qc,
                velocity_rpm=velocity, current_ma=float(self._current_setting_ma),
                velocity_feedforward_rpm=rate_rpm, gains=self.gains, current_limit_ma=limit,
                velocity_gains=self.velocity_gains)
        previous = self._sample
        if self.home_shift_qc:  # homed: the backend counts from its power-up zero
            shift = self.home_shift_qc
            raw = self.backend.step(replace(self._demand,
                                            position_qc=self._demand.position_qc - shift))
            self._sample = replace(raw, position_qc=raw.position_qc + shift)
        else:
            self._sample = self.backend.step(self._demand)
        if enabled and mode in POSITION_MODES:
            self._following_error_qc = self._demand_qc - self._sample.position_qc
            if abs(self._following_error_qc) > self._stored(int(Obj.MAX_FOLLOWING_ERROR)):
                self.fault(EmcyCode.FOLLOWING_ERROR)
        elif not enabled:
            self._demand_qc = float(self._sample.position_qc)
        # A fixed point: the same demand as the tick before, the same sample, and a
        # backend that will return it again; the next tick is then this one repeated
        # (the profile modes and the quick stop carry state of their own: never).
        self._rest = self._rest_key() if unchanged and self._sample is previous and \
            self.state != DriveState.QUICK_STOP_ACTIVE and \
            self.mode not in _NOT_AT_REST_MODES and \
            getattr(self.backend, "settled", False) else None

    def _profile_step(self, target_qc: float) -> None:
        """Trapezoidal profile generator (firmware 9.2.1), one 1 ms step towards target."""
        if not self._setpoint_ack and self._controlword & 0x10 == 0 and \
                self._profile_velocity_rpm == 0.0:
            pass  # no new set-point yet: keep moving to the last accepted target
        qc_per_rpm_tick = QUADCOUNTS_PER_TURN / 60.0 * EPOS_SAMPLE_PERIOD_S
        v_max = float(self._stored(int(Obj.PROFILE_VELOCITY))) * qc_per_rpm_tick
        a = float(self._stored(int(Obj.PROFILE_ACCELERATION))) * qc_per_rpm_tick \
            * EPOS_SAMPLE_PERIOD_S
        d = float(self._stored(int(Obj.PROFILE_DECELERATION))) * qc_per_rpm_tick \
            * EPOS_SAMPLE_PERIOD_S
        v = self._profile_velocity_rpm * qc_per_rpm_tick  # qc per tick
        remaining = target_qc - self._demand_qc
        stop_distance = v * v / (2 * d) if d > 0 else 0.0
        direction = math.copysign(1.0, remaining) if remaining else 0.0
        if abs(remaining) <= max(abs(v), 0.5) and abs(v) <= d:
            self._demand_qc = target_qc
            v = 0.0
        elif direction * v >= 0 and abs(remaining) > stop_distance:
            v = direction * min(abs(v) + a, v_max)
        else:
            v = v - math.copysign(min(abs(v), d), v)
        self._demand_qc += v
        self._profile_velocity_rpm = v / qc_per_rpm_tick

    def _ramp_velocity(self, target_rpm: float) -> float:
        a = float(self._stored(int(Obj.PROFILE_ACCELERATION))) * EPOS_SAMPLE_PERIOD_S
        v = self._profile_velocity_rpm
        v += max(-a, min(a, target_rpm - v))
        self._profile_velocity_rpm = v
        return v


class EmulatedBusNodes:
    """All emulated amplifiers of one bus on one ``canopen`` network.

    ``bus`` is any python-can bus.  On a :class:`~aaubot.platform.can.simbus.SimCanEndpoint`
    (or a hub client) frames are handled synchronously in bus time, each node arbitrating
    with its own transmit queue; on any other bus (e.g. python-can ``virtual``) a
    ``can.Notifier`` thread feeds the network."""

    HEARTBEAT_CHECK_S = 0.005
    """How often the amplifiers' heartbeat consumers look at their timers (real time)."""

    def __init__(self, bus: can.BusABC, emulators: list[EposEmulator]):
        self.bus = bus
        self.network = canopen.Network(bus)
        self.emulators = {e.node_id: e for e in emulators}
        self._notifier: can.Notifier | None = None
        self._closed = threading.Event()
        replacing = getattr(bus, "submit_replacing", None)
        clock = getattr(bus, "time", None)
        sim = getattr(bus, "sim", None)
        for e in emulators:  # the consumers run on the bus's clock (model time if simulated)
            if callable(clock):
                e.clock = clock
        if callable(getattr(bus, "add_listener", None)):  # simulated bus or hub client
            def on_frame(m: can.Message) -> None:
                self.network.notify(m.arbitration_id, m.data, m.timestamp)
                if sim is not None and not sim.scheduler.realtime:
                    self.check_heartbeats()  # model time: the frames are the only clock

            bus.add_listener(on_frame)
        else:
            self._notifier = can.Notifier(bus, self.network.listeners, 0.1)
        mailbox = getattr(bus, "mailbox_sender", None)
        for e in emulators:  # simulated bus: each node's TxPDOs straight into its mailbox
            e.attach(self.network, mailbox(node_transmitter_name(e.node_id))
                     if callable(mailbox) else replacing)
        # The consumers' timers in real time look at the bus up to where the emulation has
        # processed it (a lagging emulation has not yet delivered a heartbeat that is on
        # the wire; a silent master lets that time run on with the wall clock).
        self._processed = sim.scheduler.processed_time if sim is not None else None
        if sim is None or sim.scheduler.realtime:  # a timer thread, under the bus's lock
            self._lock = sim.scheduler.lock if sim is not None else threading.RLock()
            _HeartbeatTimer.join(self)

    def check_heartbeats(self, now: float | None = None) -> None:
        for e in self.emulators.values():
            e.check_heartbeat(now)

    def _check_timers(self) -> None:
        self.check_heartbeats(None if self._processed is None else self._processed())

    def unplug(self, node_id: int) -> None:
        """Disconnect one amplifier mid-run (its cable pulled)."""
        self.emulators[node_id].detach()

    def close(self) -> None:
        self._closed.set()
        for e in self.emulators.values():
            e.detach()
        if self._notifier is not None:
            self._notifier.stop(1.0)


class _HeartbeatTimer:
    """One timer thread for every bus group under one lock (the five buses of a run share
    their scheduler's): every ``HEARTBEAT_CHECK_S`` it runs their consumers' timers, so a
    real-time run wakes one thread, not five, per check."""

    _timers: dict[int, _HeartbeatTimer] = {}
    _registry_lock = threading.Lock()

    def __init__(self, lock) -> None:
        self.lock = lock
        self.groups: list[EmulatedBusNodes] = []

    @classmethod
    def join(cls, group: EmulatedBusNodes) -> None:
        with cls._registry_lock:
            timer = cls._timers.get(id(group._lock))
            if timer is None or timer.lock is not group._lock:
                timer = cls._timers[id(group._lock)] = cls(group._lock)
                threading.Thread(target=timer._run, daemon=True,
                                 name="epos-heartbeat").start()
            timer.groups.append(group)

    def _run(self) -> None:
        while True:
            time.sleep(EmulatedBusNodes.HEARTBEAT_CHECK_S)
            with self._registry_lock:
                self.groups = [g for g in self.groups if not g._closed.is_set()]
                groups = list(self.groups)
                if not groups:
                    if self._timers.get(id(self.lock)) is self:
                        del self._timers[id(self.lock)]
                    return
            with self.lock:
                for g in groups:
                    if not g._closed.is_set():
                        try:
                            g._check_timers()
                        except Exception:  # one group's bug must not stop the others'
                            log.exception("EPOS heartbeat consumer check failed")


def node_transmitter(msg: can.Message) -> str:
    """Which emulated node sends ``msg``: the node-ID bits of its COB-ID."""
    return f"node{msg.arbitration_id & 0x7F}"


def node_transmitter_name(node_id: int) -> str:
    """The transmitter :func:`node_transmitter` names for node ``node_id``'s frames."""
    return f"node{node_id & 0x7F}"


__all__ = ["AmplifierDemand", "EmulatedBusNodes", "EposEmulator", "MotorBackend",
           "MotorSample", "PositionRegulatorGains", "SimpleMotorBackend",
           "VelocityRegulatorGains", "node_transmitter"]
