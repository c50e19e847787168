"""The virtual AAU-BOT1: MuJoCo physics + 23 emulated EPOS amplifiers + sensors, as a RobotIO.

One control period (default 4 ms, the seed's 250 Hz) is ``n`` MuJoCo steps of 1 ms (the
EPOS sample time): every 1 ms each amplifier reads its motor's angle and speed, computes
its current (:mod:`aaubot.sim.amplifier`), and the joint gets ``sum K_T I G`` over its
motors (two on the dual-motor joints, seed 5.3.5) as the MuJoCo actuator torque.  The
rotor inertias, friction, toe springs, joint limits and torque limits are in the model
(:mod:`aaubot.robot.mjcf`).  Sensors are sampled at the end of each control period
(:mod:`aaubot.sim.sensors`).

Deterministic: MuJoCo runs single-threaded; every random number comes from one PCG64
stream seeded by :attr:`SimConfig.seed`, so the same seed and commands give the same run
bit for bit.

World frame: x forward, y left, z up, origin at the support toe joint on the floor (seed
2.1; the initial pose is placed with :meth:`RobotModel.base_on_support`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import Enum

import mujoco
import numpy as np

from aaubot.errors import AaubotError, ConfigError
from aaubot.kinematics.model import RobotModel, default_model
from aaubot.robot.description import MOTORS, RobotDescription, default_description
from aaubot.robot.joints import DUAL_MOTOR, N_JOINTS, TOES, Joint
from aaubot.robot.wiring import MOTORS_BY_INDEX, N_MOTORS, MotorSlot
from aaubot.robotio.interface import (
    AmplifierMode,
    CommandSet,
    ImuSample,
    RobotIO,
    SensorSnapshot,
    Wrench,
)
from aaubot.sim import mjkernel
from aaubot.sim.amplifier import (
    COUNTS_PER_TURN,
    RAD_S_PER_RPM,
    Amplifier,
    AmplifierConfig,
    ProfileParams,
    WebotsServo,
    qc_to_rad,
    rad_s_to_rpm,
    rad_to_qc,
    rpm_to_rad_s,
)
from aaubot.sim.epos_regulator import I_DEM, ILIM, EposRegulator, robot_substep
from aaubot.sim.model import ModelIndex, ModelVariant, load_model
from aaubot.sim.sensors import (
    POT_MAX_CODE,
    NoiseSource,
    SensorNoise,
    encoder_counts,
    potentiometer_angle,
    potentiometer_code,
    quat_mul,
    small_rotation_quat,
)

POSITION_MODES = (int(AmplifierMode.POSITION), int(AmplifierMode.PROFILE_POSITION))
_VELOCITY_MODES = (int(AmplifierMode.VELOCITY), int(AmplifierMode.PROFILE_VELOCITY))
_VALID_MODES = np.array(sorted(int(m) for m in AmplifierMode))
_INTEGRATE = {int(mujoco.mjtIntegrator.mjINT_EULER): mujoco.mj_Euler,
              int(mujoco.mjtIntegrator.mjINT_IMPLICIT): mujoco.mj_implicit,
              int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST): mujoco.mj_implicit}
"""The integration half of mj_step per integrator (RK4 has none: it runs mj_step)."""
_STAGE_VEL, _STAGE_NONE = mujoco.mjtStage.mjSTAGE_VEL, mujoco.mjtStage.mjSTAGE_NONE
_NOISE_SIZE = 2 * N_JOINTS + N_MOTORS + 4 * 3 + 3 * 3
"""Noise samples per read: motor speed and potentiometer (19 each), current (23), two FTS
(force and torque, 3 each), IMU orientation, rate and acceleration (3 each)."""


def _check(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    """mj_step's checks of the state before its forward pass."""
    mujoco.mj_checkPos(m, d)
    mujoco.mj_checkVel(m, d)


class SimulationDiverged(AaubotError):
    """MuJoCo reported an unstable integration (NaN/inf accelerations)."""


class PositionServo(Enum):
    """What executes the position modes: the emulated EPOS PID (the real robot) or the
    seed's Webots P-on-velocity servo (eq. 7.17) for reproducing its strategy-B results."""

    EPOS = "epos"
    WEBOTS = "webots"


@dataclass(frozen=True)
class SimConfig:
    """Configuration of one virtual robot."""

    control_period_s: float = 0.004  # seed: 250 Hz (DESIGN.md)
    seed: int = 0
    noise: SensorNoise = field(default_factory=SensorNoise)
    amplifier: AmplifierConfig = field(default_factory=AmplifierConfig)
    position_servo: PositionServo = PositionServo.EPOS
    webots: WebotsServo = field(default_factory=WebotsServo)
    variant: ModelVariant = field(default_factory=ModelVariant)
    support: str = "left"  # initial pose: this sole at the world origin (seed: DSP uses SSP-L)

    def __post_init__(self) -> None:
        n = self.control_period_s / self.variant.timestep_s
        if not (self.control_period_s > 0 and abs(n - round(n)) < 1e-9 and round(n) >= 1):
            raise ConfigError(f"control period {self.control_period_s} s must be a whole "
                              f"multiple of the {self.variant.timestep_s} s MuJoCo/EPOS step")
        if self.support not in ("right", "left"):
            raise ConfigError(f"support must be 'right' or 'left', not {self.support!r}")

    @property
    def substeps(self) -> int:
        return int(round(self.control_period_s / self.variant.timestep_s))


@dataclass(frozen=True)
class GroundTruth:
    """What only a simulator knows, for verification (SI, world frame)."""

    time_s: float
    base_position_m: np.ndarray  # (3,) pelvis frame origin
    base_quat_wxyz: np.ndarray  # (4,)
    base_linear_velocity_m_s: np.ndarray  # (3,) world frame
    base_angular_velocity_rad_s: np.ndarray  # (3,) world frame
    joint_position_rad: np.ndarray  # (19,) seed order and sign
    joint_velocity_rad_s: np.ndarray  # (19,)
    joint_acceleration_rad_s2: np.ndarray  # (19,)
    joint_torque_nm: np.ndarray  # (19,) actuator torques applied (0 for the toes)
    joint_axis_position_m: np.ndarray  # (19, 3) joint axis points (seed P_j)
    com_m: np.ndarray  # (3,) whole-body CoM (seed eq. 2.1)
    contact_force_right_n: np.ndarray  # (3,) floor force on the right foot (sole + toe)
    contact_force_left_n: np.ndarray  # (3,)
    cop_right_m: np.ndarray | None  # (3,) centre of pressure under the right foot
    cop_left_m: np.ndarray | None
    zmp_m: np.ndarray | None  # (3,) CoP of all floor contacts = ZMP on a flat floor

    @property
    def base_tilt_rad(self) -> float:
        """Angle between the pelvis z axis and the world z axis."""
        w, x, y, _z = self.base_quat_wxyz
        zz = 1.0 - 2.0 * (x * x + y * y)  # R[2, 2]
        return float(np.arccos(np.clip(zz, -1.0, 1.0)))


def motor_joint_gear(slot: MotorSlot, desc: RobotDescription) -> float:
    return float(desc.joint(slot.joint).gear_ratio)


class VirtualRobot(RobotIO):
    """The simulated AAU-BOT1 behind the robot-I/O interface.

    ``q0_rad``: initial seed 19-vector (default zero pose); the base is placed so that
    the ``config.support`` sole lies on the floor at the world origin (or, for a welded
    variant, where the variant says)."""

    def __init__(self, config: SimConfig | None = None, q0_rad: np.ndarray | None = None,
                 desc: RobotDescription | None = None):
        self.config = config or SimConfig()
        self.desc = desc or default_description()
        self.kin: RobotModel = default_model() if desc is None else RobotModel(self.desc)
        self.model = load_model(self.config.variant, desc)
        self.data = mujoco.MjData(self.model)
        self.index = ModelIndex.build(self.model, self.desc)
        self.control_period_s = self.config.control_period_s
        self.dt = self.model.opt.timestep
        self.lower_rad = self.desc.lower_rad
        self.upper_rad = self.desc.upper_rad
        self._gear = np.array([j.gear_ratio or 0.0 for j in self.desc.joints])
        self._slots = MOTORS_BY_INDEX
        self._motor_joint = np.array([s.joint.index for s in self._slots])
        self._motor_gear = np.array([motor_joint_gear(s, self.desc) for s in self._slots])
        self._kt = np.array([MOTORS[self.desc.joint(s.joint).motor].torque_constant_nm_per_a
                             for s in self._slots])
        self._n_motors_of_joint = np.array([j.n_motors for j in self.desc.joints])
        self._joint_anchor = np.array([self.model.body_jntadr[b] for b in self.index.joint_body])
        self._actuated = self._gear > 0
        self._gear_or_1 = np.where(self._actuated, self._gear, 1.0)
        self._sensor_adr = {n: np.arange(adr, adr + dim)
                            for n, (adr, dim) in self.index.sensor_adr.items()}
        # per geom: 1 a right-foot contact geom, 2 a left-foot one, 0 other (contact_forces)
        self._geom_side = np.zeros(self.model.ngeom, dtype=np.int8)
        for k, side in enumerate(("right", "left"), start=1):
            self._geom_side[list(self.index.foot_geoms[side])] = k
        self.reset(q0_rad)
        # load the compiled 1 ms kernel now (on scratch copies), not in the first step
        robot_substep(self.regulator.x.copy(), self.dt, self._qpos.copy(), self._qvel.copy(),
                      self._qadr, self._vadr, self._motor_gear, self._q_ref, self._motor_ktg,
                      self._motor_joint_i, self._torque_joint.copy(), self._actuator,
                      self._ctrl.copy())
        if mjkernel.AVAILABLE:  # and the period and sensor kernels (no step, no draw)
            mjkernel.robot_steps(self.model, self.data, 0, 0, self.regulator.x, self.dt,
                                 (self._qpos, self._qvel, self._qadr, self._vadr,
                                  self._motor_gear, self._q_ref, self._motor_ktg,
                                  self._motor_joint_i, self._torque_joint, self._actuator,
                                  self._ctrl))
            self._sensor_kernel(np.zeros(_NOISE_SIZE))

    # --- set-up ---------------------------------------------------------------------------
    def _make_amplifiers(self) -> list[Amplifier]:
        """The 23 amplifiers: views on one regulator bank (:attr:`regulator`) that one
        kernel call per 1 ms step advances."""
        self.regulator = EposRegulator(N_MOTORS)
        amps = []
        for k, s in enumerate(self._slots):
            spec = self.desc.joint(s.joint)
            amps.append(Amplifier(MOTORS[spec.motor], spec.gear_ratio, self.config.amplifier,
                                  max_speed_rad_s=spec.max_velocity_rad_s * spec.gear_ratio,
                                  name=s.name, bank=self.regulator, index=k))
        return amps

    def reset(self, q0_rad: np.ndarray | None = None, seed: int | None = None) -> None:
        """Reset the world (seed's revert): initial pose, amplifiers disabled, encoders
        referenced, noise stream re-seeded (``seed`` overrides the configured one)."""
        if seed is not None:
            self.config = replace(self.config, seed=int(seed))
        q0 = np.zeros(N_JOINTS) if q0_rad is None else np.asarray(q0_rad, dtype=float)
        if q0.shape != (N_JOINTS,) or not np.all(np.isfinite(q0)):
            raise ConfigError(f"initial pose must be {N_JOINTS} finite joint angles")
        if self.config.variant.joint_limits:
            bad = np.flatnonzero((q0 < self.lower_rad - 1e-9) | (q0 > self.upper_rad + 1e-9))
            if bad.size:
                j = Joint(int(bad[0]) + 1)
                raise ConfigError(f"initial angle of joint {int(j)} ({j.joint_name}) = "
                                  f"{np.degrees(q0[bad[0]]):.3f} deg is outside its Table 5.3 "
                                  "limits")
        self.q0_rad = q0.copy()
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self.index.qpos] = q0
        if self.index.base_qpos is not None:
            base = self.kin.base_on_support(q0, self.config.support)
            a = self.index.base_qpos
            d.qpos[a:a + 3] = base.translation
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, np.ascontiguousarray(base.rotation).ravel())
            d.qpos[a + 3:a + 7] = quat
        mujoco.mj_forward(m, d)
        self._fresh = True
        self.noise = NoiseSource(self.config.seed, self.config.noise)
        self.amplifiers = self._make_amplifiers()
        self._q_ref = q0.copy()  # encoder reference (ideal homing at start)
        self._webots_target = np.full(N_JOINTS, np.nan)
        self._command = CommandSet.disabled()
        self._torque_joint = np.zeros(N_JOINTS)
        self.sequence = 0
        self.steps = 0
        # reference the encoders at the start pose
        self.regulator.update(self.dt, np.zeros(N_MOTORS), np.zeros(N_MOTORS))
        # the kernel's arguments, held once (MjData's arrays are views that stay valid)
        self._qpos, self._qvel, self._ctrl = d.qpos, d.qvel, d.ctrl
        self._motor_ktg = self._kt * self._motor_gear
        self._actuator = np.ascontiguousarray(self.index.actuator, dtype=np.int64)
        self._qadr = np.ascontiguousarray(self.index.qpos, dtype=np.int64)
        self._vadr = np.ascontiguousarray(self.index.dof, dtype=np.int64)
        self._motor_joint_i = np.ascontiguousarray(self._motor_joint, dtype=np.int64)
        # the sensor kernel's arguments (read())
        sig = self.config.noise
        a = self.index.sensor_adr
        f64 = lambda v: np.ascontiguousarray(v, dtype=float)  # noqa: E731
        self._sensor_args = (self._qpos, self._qvel, self._qadr, self._vadr, f64(self._gear),
                             f64(self._gear_or_1), self._q_ref,
                             np.ascontiguousarray(self._actuated, dtype=np.bool_),
                             f64(self.lower_rad), f64(self.upper_rad))
        self._sensor_adr_args = (
            np.array([a[k][0] for k in ("right_fts_force", "right_fts_torque",
                                        "left_fts_force", "left_fts_torque")], dtype=np.int64),
            np.array([a["imu_gyro"][0], a["imu_acc"][0]], dtype=np.int64),
            np.array([sig.motor_velocity_rad_s, sig.potentiometer_lsb, sig.current_a,
                      sig.fts_force_n, sig.fts_torque_nm, sig.imu_gyro_rad_s,
                      sig.imu_accel_m_s2, sig.imu_orientation_rad]),
            qc_to_rad(1.0), RAD_S_PER_RPM, float(COUNTS_PER_TURN), float(POT_MAX_CODE))
        self._imu_quat_adr = self._sensor_adr["imu_quat"]

    # --- RobotIO --------------------------------------------------------------------------
    def write(self, command: CommandSet) -> None:
        """Hand the commands to the amplifiers (joint-side set-points, see CommandSet)."""
        modes = np.asarray(command.mode).astype(int)
        bad = (modes < -3) | (modes > 3) | (modes == 2)  # AmplifierMode: -3..1 and 3
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise ConfigError(f"motor {self._slots[k].name}: unknown amplifier mode "
                              f"{int(modes[k])}; valid: {sorted(_VALID_MODES.tolist())}")
        reg = self.regulator
        j, g = self._motor_joint, self._motor_gear
        if mjkernel.AVAILABLE and self.config.position_servo is PositionServo.EPOS:
            self._webots_target[:] = np.nan
            err = mjkernel.write_setpoints(
                reg.x, modes, np.asarray(command.position_rad, dtype=float),
                np.asarray(command.velocity_rad_s, dtype=float),
                np.asarray(command.current_a, dtype=float), g, self._motor_joint_i,
                self._q_ref, float(COUNTS_PER_TURN))
            if err > 0:
                raise ValueError(f"{self._slots[err - 1].name}: position target must be finite")
            if err == -1:
                raise ValueError("velocity target must be finite")
            if err == -2:
                raise ValueError("current target must be finite")
            self._command = command
            return
        position = (modes == POSITION_MODES[0]) | (modes == POSITION_MODES[1])
        self._webots_target[:] = np.nan
        if self.config.position_servo is PositionServo.WEBOTS and position.any():
            self._webots_target[j[position]] = np.asarray(command.position_rad)[position]
            modes = np.where(position, int(AmplifierMode.DISABLED), modes)
            position = np.zeros(N_MOTORS, dtype=bool)
        reg.set_modes(modes)
        if position.any():
            qc = rad_to_qc(g[position] * (np.asarray(command.position_rad, dtype=float)[position]
                                          - self._q_ref[j[position]]))
            if not np.all(np.isfinite(qc)):
                k = int(np.flatnonzero(position)[np.flatnonzero(~np.isfinite(qc))[0]])
                raise ValueError(f"{self._slots[k].name}: position target must be finite")
            reg.set_position_qc(position, qc)
        velocity = (modes == _VELOCITY_MODES[0]) | (modes == _VELOCITY_MODES[1])
        if velocity.any():
            w = g[velocity] * np.asarray(command.velocity_rad_s, dtype=float)[velocity]
            if not np.all(np.isfinite(w)):
                raise ValueError("velocity target must be finite")
            reg.set_velocity(velocity, w)
        current = modes == int(AmplifierMode.CURRENT)
        if current.any():
            i = np.asarray(command.current_a, dtype=float)[current]
            if not np.all(np.isfinite(i)):
                raise ValueError("current target must be finite")
            reg.set_current(current, i)
        self._command = command

    def set_profile(self, joint: Joint | int | str, velocity_rad_s: float | None = None,
                    acceleration_rad_s2: float | None = None,
                    deceleration_rad_s2: float | None = None) -> None:
        """Profile velocity / acceleration / deceleration of a joint's amplifiers, joint side
        (seed Table 4.2 set_theta_vel / set_theta_acc; objects 0x6081/0x6083/0x6084)."""
        j = Joint.parse(joint)
        for k, amp in enumerate(self.amplifiers):
            if self._slots[k].joint != j:
                continue
            g = self._motor_gear[k]
            p = amp.profile
            amp.set_profile(ProfileParams(
                p.velocity_rad_s if velocity_rad_s is None else velocity_rad_s * g,
                p.acceleration_rad_s2 if acceleration_rad_s2 is None else acceleration_rad_s2 * g,
                p.deceleration_rad_s2 if deceleration_rad_s2 is None else deceleration_rad_s2 * g))

    def fault_reset(self) -> None:
        self.regulator.fault_reset()

    def step(self, n_periods: int = 1) -> None:
        """Advance ``n_periods`` control periods (lockstep: nothing moves between calls).

        Each 1 ms: one call of :func:`~aaubot.sim.epos_regulator.robot_substep` (all 23
        amplifiers read their encoders, run their cycle and set the joint torques) and one
        ``mj_step``; the per-step Python is those two calls."""
        m, d = self.model, self.data
        n = n_periods * self.config.substeps
        dt = self.dt
        x = self.regulator.x
        args = (self._qpos, self._qvel, self._qadr, self._vadr, self._motor_gear, self._q_ref,
                self._motor_ktg, self._motor_joint_i, self._torque_joint, self._actuator,
                self._ctrl)
        webots_j = np.flatnonzero(np.isfinite(self._webots_target))
        integrate = _INTEGRATE.get(int(m.opt.integrator))
        if webots_j.size or integrate is None:
            self._step_webots(n, webots_j, args)
        else:
            # mj_step = checks + mj_forward + integration; here the forward skips what
            # cannot have changed: the sensors (read() runs its own mj_forward), and in the
            # first step after a read the position and velocity stages it computed at
            # this very state (the ctrl enters only at the actuation stage).  Bit for bit
            # the same trajectory as mj_step (tests/sim/test_robot.py).
            stage = _STAGE_VEL if self._fresh else _STAGE_NONE
            if mjkernel.AVAILABLE:  # the same calls, in one compiled kernel
                mjkernel.robot_steps(m, d, n, int(stage), x, dt, args)
                n_py = 0
            else:
                n_py = n
            substep, skip, check = robot_substep, mujoco.mj_forwardSkip, _check
            for _ in range(n_py):
                substep(x, dt, *args)
                check(m, d)
                skip(m, d, stage, 1)
                mujoco.mj_checkAcc(m, d)
                integrate(m, d)
                stage = _STAGE_NONE
        self.steps += n
        self._fresh = False
        if not np.all(np.isfinite(d.qacc)) or d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number:
            raise SimulationDiverged(f"MuJoCo integration diverged at t = {d.time:.3f} s")

    def _step_webots(self, n: int, webots_j: np.ndarray, args: tuple) -> None:
        """The steps with the seed's Webots servo on some joints (eq. 7.17): the amplifier
        torques of the kernel, then the servo's torque on those joints, then mj_step."""
        m, d, idx = self.model, self.data, self.index
        servo, tau, act = self.config.webots, self._torque_joint, idx.actuator
        vadr = idx.dof
        for _ in range(n):
            robot_substep(self.regulator.x, self.dt, *args)
            q, v = d.qpos[idx.qpos], d.qvel[vadr]
            for j in webots_j:  # (none: an integrator without a split step, RK4)
                bias = d.qfrc_bias[vadr[j]] - d.qfrc_passive[vadr[j]]
                tau[j] = servo.torque_nm(self._webots_target[j], q[j], v[j],
                                         d.M[idx.mass_diag[j]], bias, self.dt)
            d.ctrl[act[act >= 0]] = tau[act >= 0]
            mujoco.mj_step(m, d)

    # --- hooks for an external amplifier emulation (platform CANopen emulator) ---------
    def motor_angles_rad(self) -> tuple[np.ndarray, np.ndarray]:
        """(23,) motor angles from the encoder reference and (23,) motor speeds, Table K.1
        order: ``G (q - q_ref)``, ``G q'`` - what each amplifier's encoder sees."""
        q = self.data.qpos[self.index.qpos][self._motor_joint]
        v = self.data.qvel[self.index.dof][self._motor_joint]
        return self._motor_gear * (q - self._q_ref[self._motor_joint]), self._motor_gear * v

    def step_currents(self, current_a: np.ndarray, n_steps: int = 1) -> None:
        """Advance ``n_steps`` 1 ms steps with the 23 motor currents given (A), bypassing
        the built-in amplifiers: for an external EPOS emulation that runs its own
        regulators and asks for the motor state every 1 ms (:meth:`motor_angles_rad`).
        The currents are clipped to each motor's limit (D7)."""
        i = np.asarray(current_a, dtype=float)
        if i.shape != (N_MOTORS,) or not np.all(np.isfinite(i)):
            raise ConfigError(f"need {N_MOTORS} finite motor currents")
        lim = self.regulator.x[ILIM]
        i = np.clip(i, -lim, lim)
        tau = np.zeros(N_JOINTS)
        np.add.at(tau, self._motor_joint, self._kt * self._motor_gear * i)
        act = self.index.actuator
        self.regulator.x[I_DEM] = i
        for _ in range(int(n_steps)):
            self.data.ctrl[act[act >= 0]] = tau[act >= 0]
            mujoco.mj_step(self.model, self.data)
            self.steps += 1
        self._torque_joint = tau
        self._fresh = False

    def _forward(self) -> None:
        if not self._fresh:
            mujoco.mj_forward(self.model, self.data)
            self._fresh = True

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def read(self) -> SensorSnapshot:
        """Sensor values at the end of the last control period, with seeded noise."""
        self._forward()
        d, nz = self.data, self.noise
        # every noise sample of the period in one draw, in the order of the sensors below
        # (the stream is the same as drawing them one sensor after the other)
        z = nz.rng.standard_normal(_NOISE_SIZE)
        if mjkernel.AVAILABLE:
            out = self._sensor_kernel(z)
            n, m = N_JOINTS, N_MOTORS
            q_enc, v_enc, q_pot = out[:n], out[n:2 * n], out[2 * n:3 * n]
            i_meas = out[3 * n:3 * n + m]
            f = out[3 * n + m:]
            fts_right, fts_left = Wrench(f[0:3], f[3:6]), Wrench(f[6:9], f[9:12])
            rotvec, gyro, acc = f[12:15], f[15:18], f[18:21]
            quat = quat_mul(d.sensordata[self._imu_quat_adr], small_rotation_quat(rotvec))
            imu = ImuSample(quat / np.linalg.norm(quat), gyro, acc)
        else:
            q_enc, v_enc, q_pot, i_meas, fts_right, fts_left, imu = self._sensor_numpy(z)
        fts = {"right": fts_right, "left": fts_left}
        self.sequence += 1
        return SensorSnapshot(
            time_s=float(d.time), sequence=self.sequence, joint_position_rad=q_enc,
            joint_velocity_rad_s=v_enc, joint_absolute_rad=q_pot, motor_current_a=i_meas,
            fts_right=fts["right"], fts_left=fts["left"], imu=imu,
            amplifier_fault=self.regulator.fault,
            valid={"encoders": True, "potentiometers": True, "currents": True, "fts": True,
                   "imu": True})

    def _sensor_numpy(self, z: np.ndarray) -> tuple:
        """The sensor models in numpy (the reference of :func:`mjkernel.sensor_models`)."""
        d, sig = self.data, self.noise.noise
        q = d.qpos[self._qadr]
        v = d.qvel[self._vadr]
        actuated = self._actuated
        # Relative motor encoders through the gear (seed 3.3), referenced at start.
        counts = encoder_counts(self._gear * (q - self._q_ref))
        q_enc = np.where(actuated, self._q_ref + qc_to_rad(1.0) * counts
                         / self._gear_or_1, np.nan)
        # EPOS velocity actual, whole rpm (object 0x606C).
        w_m = self._gear * v + sig.motor_velocity_rad_s * z[0:19]
        v_enc = np.where(actuated, rpm_to_rad_s(np.round(rad_s_to_rpm(w_m)))
                         / self._gear_or_1, np.nan)
        code = potentiometer_code(q, self.lower_rad, self.upper_rad,
                                  sig.potentiometer_lsb * z[19:38])
        q_pot = np.where(actuated, potentiometer_angle(code, self.lower_rad, self.upper_rad),
                         np.nan)
        i = self.regulator.current_a.copy()
        i_meas = np.round((i + sig.current_a * z[38:61]) * 1000.0) / 1000.0
        # MuJoCo's force/torque sensors give the wrench of the leg (parent) on the foot
        # subtree (child); the FTS reports the foot's wrench on the leg: negated.
        sd = d.sensordata
        a = self._sensor_adr
        fts_right = Wrench(-sd[a["right_fts_force"]] + sig.fts_force_n * z[61:64],
                           -sd[a["right_fts_torque"]] + sig.fts_torque_nm * z[64:67])
        fts_left = Wrench(-sd[a["left_fts_force"]] + sig.fts_force_n * z[67:70],
                          -sd[a["left_fts_torque"]] + sig.fts_torque_nm * z[70:73])
        quat = quat_mul(sd[a["imu_quat"]],
                        small_rotation_quat(sig.imu_orientation_rad * z[73:76]))
        imu = ImuSample(quat / np.linalg.norm(quat),
                        sd[a["imu_gyro"]] + sig.imu_gyro_rad_s * z[76:79],
                        sd[a["imu_acc"]] + sig.imu_accel_m_s2 * z[79:82])
        return q_enc, v_enc, q_pot, i_meas, fts_right, fts_left, imu

    def _sensor_kernel(self, z: np.ndarray) -> np.ndarray:
        """The sensor models in one compiled call: (3 x 19 encoder, velocity and
        potentiometer angles, 23 currents, 12 FTS, 3 orientation-noise rotation vector,
        3 gyro, 3 accelerometer) (:func:`aaubot.sim.mjkernel.sensor_models`)."""
        out = np.empty(3 * N_JOINTS + N_MOTORS + 21)
        mjkernel.sensor_models(out, z, *self._sensor_args, self.regulator.x[I_DEM],
                               self.data.sensordata, *self._sensor_adr_args)
        return out

    def _sensor(self, name: str) -> np.ndarray:
        adr, dim = self.index.sensor_adr[name]
        return self.data.sensordata[adr:adr + dim].copy()

    # --- ground truth ---------------------------------------------------------------------
    def contact_forces(self) -> dict[str, list[tuple[np.ndarray, np.ndarray]]]:
        """Per foot, the floor contacts as (point in world, force on the foot in world)."""
        self._forward()
        m, d, idx = self.model, self.data, self.index
        out: dict[str, list] = {"right": [], "left": []}
        n = d.ncon
        if n == 0:
            return out
        con = d.contact
        geom = con.geom[:n]
        frames, pos = con.frame[:n], con.pos[:n]  # one fetch each (a property copies)
        arrays = self.floor_contact_arrays()
        if arrays is not None:
            side, pos, force = arrays
            sl = side.tolist()
            out["right"] = [(pos[c], force[c]) for c in range(n) if sl[c] == 1]
            out["left"] = [(pos[c], force[c]) for c in range(n) if sl[c] == 2]
            return out
        f6 = np.zeros(6)
        on_floor = (geom[:, 0] == idx.floor_geom) | (geom[:, 1] == idx.floor_geom)
        side0, side1 = self._geom_side[geom[:, 0]], self._geom_side[geom[:, 1]]
        for s, side in enumerate(("right", "left"), start=1):
            g1_foot = side0 == s
            for c in np.flatnonzero(on_floor & (g1_foot | (side1 == s))).tolist():
                mujoco.mj_contactForce(m, d, c, f6)
                frame = frames[c].reshape(3, 3)
                f_world = frame.T @ f6[:3]  # force of geom1 on geom2, world axes
                if g1_foot[c]:  # the foot is geom1: it receives the opposite
                    f_world = -f_world
                out[side].append((pos[c].copy(), f_world))
        return out

    def floor_contact_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The contacts of :meth:`contact_forces` as arrays over all ``ncon`` contacts:
        side (1 right foot, 2 left, 0 not a foot-floor contact), point (ncon, 3) and force
        on the foot (ncon, 3), world frame; None where the compiled kernel does not apply
        (no numba, or a pyramidal friction cone)."""
        m, d = self.model, self.data
        if not (mjkernel.AVAILABLE and m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC):
            return None
        self._forward()
        n = d.ncon
        con = d.contact
        side = np.empty(n, dtype=np.int8)
        force = np.empty((n, 3))
        if n:
            mjkernel.floor_contacts(d.efc_force, con.efc_address[:n], con.dim[:n],
                                    np.ascontiguousarray(con.geom[:n]),
                                    np.ascontiguousarray(con.frame[:n]), n,
                                    self.index.floor_geom, self._geom_side, side, force)
        return side, np.array(con.pos[:n]), force

    @staticmethod
    def _cop(contacts: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray | None:
        fz = sum(f[2] for _, f in contacts)
        if fz <= 1e-9:
            return None
        return sum(p * f[2] for p, f in contacts) / fz

    def ground_truth(self, contacts: dict | None = None) -> GroundTruth:
        """The true state now; ``contacts``: :meth:`contact_forces` if already taken."""
        self._forward()
        d, idx = self.data, self.index
        if contacts is None:
            contacts = self.contact_forces()
        if idx.base_qpos is not None:
            a = idx.base_qpos
            pos, quat = d.qpos[a:a + 3].copy(), d.qpos[a + 3:a + 7].copy()
            vel_local = d.qvel[0:6]
            R = d.xmat[idx.link_body[0]].reshape(3, 3)
            lin = vel_local[0:3].copy()  # free joint: linear velocity in world frame
            ang = R @ vel_local[3:6]  # angular velocity in the body frame
        else:
            b = idx.link_body[0]
            pos, quat = d.xpos[b].copy(), d.xquat[b].copy()
            lin, ang = np.zeros(3), np.zeros(3)
        tau = np.zeros(N_JOINTS)
        mask = idx.actuator >= 0
        tau[mask] = d.actuator_force[idx.actuator[mask]]
        all_contacts = contacts["right"] + contacts["left"]
        return GroundTruth(
            time_s=float(d.time), base_position_m=pos, base_quat_wxyz=quat,
            base_linear_velocity_m_s=lin, base_angular_velocity_rad_s=ang,
            joint_position_rad=d.qpos[idx.qpos].copy(),
            joint_velocity_rad_s=d.qvel[idx.dof].copy(),
            joint_acceleration_rad_s2=d.qacc[idx.dof].copy(),
            joint_torque_nm=tau,
            joint_axis_position_m=d.xanchor[self._joint_anchor],
            com_m=d.subtree_com[idx.link_body[0]].copy(),
            contact_force_right_n=sum((f for _, f in contacts["right"]), np.zeros(3)),
            contact_force_left_n=sum((f for _, f in contacts["left"]), np.zeros(3)),
            cop_right_m=self._cop(contacts["right"]), cop_left_m=self._cop(contacts["left"]),
            zmp_m=self._cop(all_contacts))

    def body_kinematics(self, bodies: np.ndarray, points: str) -> tuple[np.ndarray, ...]:
        """World position, velocity and acceleration (each (n, 3)) of a point on each body:
        ``points='origin'`` the body frame origin (= its parent joint's axis point here),
        ``'com'`` the body's CoM.  Accelerations are classical (gravity excluded) and, like
        ``GroundTruth.joint_acceleration_rad_s2``, those of the state at the end of the
        period under the torques applied during its last 1 ms step (the amplifiers compute
        the next step's torques from this state; their sample-to-sample ripple makes the
        acceleration jump at every step boundary)."""
        self._forward()
        m, d = self.model, self.data
        mujoco.mj_rnePostConstraint(m, d)
        n = len(bodies)
        p, v, a = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        res = np.zeros(6)
        g = m.opt.gravity
        for k, b in enumerate(bodies):
            b = int(b)
            origin = d.xpos[b]
            point = origin if points == "origin" else d.xipos[b]
            r = point - origin
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, b, res, 0)
            w, v0 = res[:3].copy(), res[3:].copy()
            mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_XBODY, b, res, 0)
            dw, a0 = res[:3].copy(), res[3:].copy()
            p[k] = point
            v[k] = v0 + np.cross(w, r)
            # mj_objectAcceleration gives the classical acceleration of the frame origin
            # (omega x v included) in MuJoCo's gravity-offset convention (the world
            # accelerates at -g): add g back.
            a[k] = a0 + g + np.cross(dw, r) + np.cross(w, np.cross(w, r))
        return p, v, a

    def joint_point_kinematics(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Seed P_j: (19, 3) position, velocity, acceleration of every joint's axis point."""
        return self.body_kinematics(self.index.joint_body, "origin")

    def link_com_kinematics(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Seed P: (n_links, 3) CoM position, velocity, acceleration, description link order."""
        return self.body_kinematics(self.index.link_body, "com")

    def close(self) -> None:
        self.write(CommandSet.disabled())


# --- command helpers ---------------------------------------------------------------------
def joint_to_motor(values_19: np.ndarray) -> np.ndarray:
    """Copy a joint 19-vector to the 23 motors (both motors of a dual joint get the value)."""
    v = np.asarray(values_19, dtype=float)
    return np.array([v[s.joint.index] for s in MOTORS_BY_INDEX])


def motor_modes(mode: AmplifierMode, single_motor: bool = False) -> np.ndarray:
    """Every motor in ``mode``; ``single_motor``: the second motors of the dual joints
    disabled (the seed's fallback, 7.3.1 approach 3)."""
    modes = np.full(N_MOTORS, int(mode))
    if single_motor:
        for k, s in enumerate(MOTORS_BY_INDEX):
            if s.unit == 2:
                modes[k] = int(AmplifierMode.DISABLED)
    return modes


def position_command(q_target_rad: np.ndarray,
                     mode: AmplifierMode = AmplifierMode.PROFILE_POSITION,
                     single_motor: bool = False) -> CommandSet:
    """All actuated joints to the targets in a position mode (toe entries are ignored)."""
    z = np.zeros(N_MOTORS)
    return CommandSet(motor_modes(mode, single_motor), joint_to_motor(q_target_rad), z, z.copy())


def torque_command(tau_joint_nm: np.ndarray, desc: RobotDescription | None = None,
                   share_first: np.ndarray | float = 0.5) -> CommandSet:
    """Current mode for joint torques: ``I = tau / (K_T G)`` per joint, split over the two
    motors of a dual joint with ``share_first`` (fraction for motor 1; 0.5 = equal load
    sharing, 1.0 = single-motor fallback)."""
    desc = desc or default_description()
    tau = np.asarray(tau_joint_nm, dtype=float)
    share = np.broadcast_to(np.asarray(share_first, dtype=float), (N_JOINTS,))
    current = np.zeros(N_MOTORS)
    for k, s in enumerate(MOTORS_BY_INDEX):
        spec = desc.joint(s.joint)
        i_total = tau[s.joint.index] / (MOTORS[spec.motor].torque_constant_nm_per_a
                                        * spec.gear_ratio)
        if s.joint in DUAL_MOTOR:
            f = share[s.joint.index] if s.unit == 1 else 1.0 - share[s.joint.index]
            current[k] = f * i_total
        else:
            current[k] = i_total
    z = np.zeros(N_MOTORS)
    return CommandSet(np.full(N_MOTORS, int(AmplifierMode.CURRENT)), z, z.copy(), current)


__all__ = ["GroundTruth", "PositionServo", "SimConfig", "SimulationDiverged", "TOES",
           "VirtualRobot", "joint_to_motor", "motor_modes", "position_command",
           "torque_command"]
