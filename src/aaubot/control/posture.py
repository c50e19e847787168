"""Strategy B posture control (seed 7.3.1): the EPOS position loops track the trajectory,
and both motors of every dual-motor joint share the load.

Per joint the amplifier runs its own loop at 1 ms (seed Fig. 7.10-7.11, Table 7.1); the
control loop sends one set-point per period.  Modes (:class:`PostureMode`):

* ``PROFILE_POSITION`` -- the seed's choice: target -> trajectory generator -> PID + feed-forward;
* ``POSITION`` -- the period's sample straight into the PID (no generator); default (K2);
* ``VELOCITY`` -- cascade: the EPOS velocity PI runs at 1 ms on
  ``qd_cmd = qd_d + k_p (q_d - q_meas)`` from this loop (smooth currents, no set-point
  kick of the PID's D term; K2).  The demand ``q_d`` is the reference through a rate limit
  of ``demand_velocity_fraction`` x the Table 5.2 joint speed and
  ``demand_acceleration_rad_s2`` -- the job of the EPOS trajectory generator in profile
  position mode: equal to the reference while it moves less than the speed limit per
  period, a trapezoidal ramp after a jump.  The command's position field carries ``q_d`` (the
  supervisor's following-error check works on it).

Dual-motor joints 3, 4, 5, 10, 11, 12 (Table 5.2) -- :class:`LoadSharing`:

* ``MASTER_SLAVE`` (default, K3): motor 1 runs the joint's loop; motor 2 runs in current mode
  and gets motor 1's measured current, optionally through a first-order low-pass
  ``i_2 <- i_2 + (h / (tau + h)) (i_1 - i_2)`` (default tau = 0: the last measurement).
  In steady state both carry half the load
  (the seed's goal: "distribute the torque of a joint evenly amongst two DC motors"); only
  one integrator exists, so the two loops cannot fight over an encoder bias or belt slack
  (the seed's Fig. 7.14 problem); a low-pass can keep the 1 ms PID chatter of the position
  modes off motor 2.
* ``BOTH_POSITION`` -- both motors in the joint's loop with the same target (Fig. 7.14).
* ``SINGLE_MOTOR`` -- motor 2 disabled (the seed's approach 3).

The load imbalance reported (:class:`ImbalanceMeter`) is judged on window means of the
two measured currents: ``|mean I_1 - mean I_2| / max(|mean I_1| + |mean I_2|, f I_max)``,
0 for equal sharing, 1 for one motor alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from aaubot.errors import ConfigError
from aaubot.robot.description import MOTORS, RobotDescription, default_description
from aaubot.robot.joints import DUAL_MOTOR, N_JOINTS
from aaubot.robot.wiring import MOTORS_BY_INDEX, N_MOTORS
from aaubot.robotio.interface import AmplifierMode

MOTOR_JOINT = np.array([s.joint.index for s in MOTORS_BY_INDEX])
"""Joint index (0..18) of every motor 0..22 (Table K.1 order)."""
MASTER = np.array([next(s.index for s in MOTORS_BY_INDEX if s.joint == j and s.unit == 1)
                   for j in DUAL_MOTOR])
SLAVE = np.array([next(s.index for s in MOTORS_BY_INDEX if s.joint == j and s.unit == 2)
                  for j in DUAL_MOTOR])


class PostureMode(Enum):
    PROFILE_POSITION = "profile_position"
    POSITION = "position"
    VELOCITY = "velocity"

    @property
    def amplifier_mode(self) -> AmplifierMode:
        return {PostureMode.PROFILE_POSITION: AmplifierMode.PROFILE_POSITION,
                PostureMode.POSITION: AmplifierMode.POSITION,
                PostureMode.VELOCITY: AmplifierMode.VELOCITY}[self]


class LoadSharingMethod(Enum):
    MASTER_SLAVE = "master_slave"
    BOTH_POSITION = "both_position"
    SINGLE_MOTOR = "single_motor"


def _enum(cls, value: str, key: str):
    try:
        return cls(str(value))
    except ValueError:
        raise ConfigError(f"{key} = {value!r}; choose one of "
                          f"{', '.join(m.value for m in cls)}") from None


@dataclass(frozen=True)
class PostureConfig:
    mode: PostureMode = PostureMode.POSITION
    sharing: LoadSharingMethod = LoadSharingMethod.MASTER_SLAVE
    slave_filter_time_constant_s: float = 0.0
    velocity_loop_gain_per_s: float = 20.0  # VELOCITY cascade outer gain k_p
    demand_velocity_fraction: float = 0.5  # demand rate limit: this x Table 5.2 (VELOCITY)
    demand_acceleration_rad_s2: float = 10.0  # demand acceleration limit (VELOCITY)

    @classmethod
    def from_dict(cls, posture: dict, sharing: dict) -> PostureConfig:
        tau = float(sharing["slave_filter_time_constant_s"])
        if tau < 0:
            raise ConfigError("control.load_sharing.slave_filter_time_constant_s must be >= 0")
        return cls(_enum(PostureMode, posture["mode"], "control.posture.mode"),
                   _enum(LoadSharingMethod, sharing["method"], "control.load_sharing.method"),
                   tau, float(posture["velocity_loop_gain_per_s"]),
                   float(posture["demand_velocity_fraction"]),
                   float(posture["demand_acceleration_rad_s2"]))


class PostureController:
    """Joint set-points and modes for the 23 amplifiers from the joint reference.

    :meth:`update` fills the motor arrays of a command in place.  Joints listed in
    ``current_joints`` (e.g. the torso joints under the torso LQG) are left to their
    controller: their motors get CURRENT mode and the current the caller supplies."""

    def __init__(self, config: PostureConfig | None = None, period_s: float = 0.004):
        self.config = config or PostureConfig()
        self.period_s = float(period_s)
        self.mode = np.full(N_MOTORS, int(self.config.mode.amplifier_mode))
        sharing = self.config.sharing
        if sharing is LoadSharingMethod.MASTER_SLAVE:
            self.mode[SLAVE] = int(AmplifierMode.CURRENT)
        elif sharing is LoadSharingMethod.SINGLE_MOTOR:
            self.mode[SLAVE] = int(AmplifierMode.DISABLED)
        tau = self.config.slave_filter_time_constant_s
        self._alpha = self.period_s / (tau + self.period_s)
        vmax = default_description().max_velocity_rad_s  # Table 5.2 (inf for the toes)
        self._v_max = np.where(np.isfinite(vmax), vmax, 1e6) * self.config.demand_velocity_fraction
        self._step_max = self._v_max * self.period_s
        self._acc_max = self.config.demand_acceleration_rad_s2
        self.reset()

    def reset(self) -> None:
        self._slave_current_a = np.zeros(len(SLAVE))
        self._demand: np.ndarray | None = None
        self._demand_v: np.ndarray | None = None

    def update(self, q_ref_rad: np.ndarray, qd_ref_rad_s: np.ndarray,
               q_meas_rad: np.ndarray, motor_current_a: np.ndarray,
               mode: np.ndarray, position_rad: np.ndarray, velocity_rad_s: np.ndarray,
               current_a: np.ndarray) -> None:
        """Fill ``mode``, ``position_rad``, ``velocity_rad_s``, ``current_a`` (23 each)."""
        mode[:] = self.mode
        if self.config.mode is PostureMode.VELOCITY:
            # demand: the reference through a trapezoidal generator (what the EPOS does in
            # profile position mode): equal to it while the gait moves smoothly, a ramp
            # with the velocity and acceleration limits after a jump
            if self._demand is None:
                self._demand, self._demand_v = q_ref_rad.copy(), np.zeros_like(q_ref_rad)
            T = self.period_s
            d = q_ref_rad - self._demand
            follow = np.abs(d) <= self._step_max  # within one period's travel: follow
            if follow.all():  # the usual case while walking: demand = reference
                self._demand[:] = q_ref_rad
                self._demand_v[:] = qd_ref_rad_s
            else:
                v_brake = np.sign(d) * np.sqrt(2.0 * self._acc_max * np.abs(d))
                v_goal = np.minimum(np.maximum(v_brake, -self._v_max), self._v_max)
                dv = np.minimum(np.maximum(v_goal - self._demand_v, -self._acc_max * T),
                                self._acc_max * T)
                v_new = np.where(follow, qd_ref_rad_s, self._demand_v + dv)
                step = np.where(follow, d, 0.5 * (self._demand_v + v_new) * T)
                overshoot = ~follow & (np.abs(step) > np.abs(d))
                step = np.where(overshoot, d, step)
                self._demand += step
                self._demand_v = np.where(overshoot, 0.0, v_new)
            q = np.where(np.isfinite(q_meas_rad), q_meas_rad, self._demand)
            v = self._demand_v + self.config.velocity_loop_gain_per_s * (self._demand - q)
            velocity_rad_s[:] = v[MOTOR_JOINT]
            position_rad[:] = self._demand[MOTOR_JOINT]
        else:
            position_rad[:] = q_ref_rad[MOTOR_JOINT]
            velocity_rad_s[:] = qd_ref_rad_s[MOTOR_JOINT]
        current_a[:] = 0.0
        if self.config.sharing is LoadSharingMethod.MASTER_SLAVE:
            i1 = motor_current_a[MASTER]
            i1 = np.where(np.isfinite(i1), i1, 0.0)
            self._slave_current_a += self._alpha * (i1 - self._slave_current_a)
            current_a[SLAVE] = self._slave_current_a

    @property
    def slave_current_a(self) -> np.ndarray:
        return self._slave_current_a.copy()


class ImbalanceMeter:
    """Load imbalance of the dual-motor joints from window means of the measured currents
    (module docstring); :attr:`max_imbalance` over all windows and joints."""

    def __init__(self, period_s: float, window_s: float = 0.2, floor_fraction: float = 0.1,
                 desc: RobotDescription | None = None):
        desc = desc or default_description()
        self.n = max(1, int(round(window_s / period_s)))
        self.floor_a = np.array([floor_fraction * 2 * MOTORS[desc.joint(j).motor].max_current_a
                                 for j in DUAL_MOTOR])
        self.reset()

    def reset(self) -> None:
        self._sum = np.zeros((len(DUAL_MOTOR), 2))
        self._count = 0
        self.max_imbalance = 0.0
        self.max_joint: int | None = None
        self.windows: list[np.ndarray] = []

    def update(self, motor_current_a: np.ndarray) -> None:
        i = np.nan_to_num(motor_current_a)
        self._sum[:, 0] += i[MASTER]
        self._sum[:, 1] += i[SLAVE]
        self._count += 1
        if self._count >= self.n:
            m = self._sum / self._count
            r = np.abs(m[:, 0] - m[:, 1]) / np.maximum(np.abs(m).sum(axis=1), self.floor_a)
            self.windows.append(r)
            k = int(np.argmax(r))
            if r[k] > self.max_imbalance:
                self.max_imbalance, self.max_joint = float(r[k]), int(DUAL_MOTOR[k])
            self._sum[:] = 0.0
            self._count = 0


def joint_vector_of_motors(values_23: np.ndarray, reduce: str = "first") -> np.ndarray:
    """A 19-vector from motor values (``first``: motor 1 of each joint; ``sum``: both)."""
    out = np.zeros(N_JOINTS)
    if reduce == "sum":
        np.add.at(out, MOTOR_JOINT, values_23)
    else:
        out[MOTOR_JOINT[::-1]] = np.asarray(values_23)[::-1]
    return out


__all__ = ["MASTER", "MOTOR_JOINT", "SLAVE", "ImbalanceMeter", "LoadSharingMethod",
           "PostureConfig", "PostureController", "PostureMode", "joint_vector_of_motors"]
