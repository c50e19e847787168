"""Support-phase estimator: the hybrid automaton of seed 5.6 (eq. 5.34-5.38).

H = (Q, X, Init, f, Dom, E, G, R) (5.34) with the discrete states q1..q10 of
:class:`~aaubot.dynamics.phases.SupportPhase` (5.35), Init = DSP-L with all angles zero
(5.37), and guards on the foot heights z_r, z_l, the foot pitches O_rlp, O_llp, the toe
angles theta_1, theta_14 and the foot positions x_r, x_l (5.38).

Eq. 5.38 as printed compares signed angles with single thresholds epsilon_1..6 and has
guards that overlap or leave gaps (e.g. q3 asks for a flat left foot *and* a bent left
toe).  We evaluate the same signals per foot, in the meaning of the phase names (seed 2.2):

* foot down:      z < eps_z (height of the foot's lowest sole point)
* on its toe:     down and |toe angle| > eps_toe (the heel is lifted, the foot pivots on
                  the toe; the toe angle is negative in toe-off, D4)
* heel only:      down, not on its toe and foot pitch < -eps_pitch (toe up: heel strike)
* rear foot:      the one with the smaller x (seed 2.2: "the rear foot ... is indicated")

then: one foot down -> SSP-X (-T if on its toe); both down -> DSP-<rear> with -T when the
rear foot is on its toe and -TH when, in addition, the front foot is on its heel; no foot
down (a jump, or lifted off the ground) -> the phase is held.

Hysteresis (deviation Y6): every threshold is a pair (enter, leave), so a signal must cross
the whole band to switch its boolean, and a phase must be proposed for ``min_dwell``
consecutive samples before the estimator switches; together these stop chattering on noisy
measurements.  Bands and dwell are configurable; the defaults are our choice (the seed's
epsilons were "determined experimentally" and not printed).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from aaubot.dynamics.phases import SupportPhase
from aaubot.errors import ConfigError


@dataclass(frozen=True)
class Band:
    """Hysteresis band: the boolean turns on above ``on`` and off below ``off`` (on >= off)."""

    on: float
    off: float

    def __post_init__(self) -> None:
        if not self.on >= self.off:
            raise ConfigError(f"hysteresis band needs on >= off, got on={self.on}, off={self.off}")

    def update(self, state: bool, value: float) -> bool:
        """Next state: an on boolean stays on while value > off; an off one turns on when
        value > on."""
        return value > self.off if state else value > self.on


@dataclass(frozen=True)
class PhaseThresholds:
    """The epsilons of eq. 5.38 as hysteresis bands (SI: m, rad)."""

    # foot "up" (not touching): height above the ground (eps_1 for right, eps_2 for left)
    foot_up_m: Band = field(default_factory=lambda: Band(0.015, 0.005))
    # toe bent: |theta_1| / |theta_14| (eps_5, eps_6)
    toe_bent_rad: Band = field(default_factory=lambda: Band(np.radians(5.0), np.radians(2.0)))
    # heel only: -foot pitch, toe up (eps_3, eps_4)
    heel_only_rad: Band = field(default_factory=lambda: Band(np.radians(5.0), np.radians(2.0)))
    # rear foot: x of the other foot minus x of this foot (x_r < x_l etc.)
    rear_margin_m: float = 0.02
    min_dwell: int = 2  # samples a new phase must persist before it is taken


@dataclass(frozen=True)
class PhaseInputs:
    """One sample of the signals of eq. 5.38 (SI units, world frame, seed sign).

    z is the height of the foot's lowest sole point above the ground (so a heel strike,
    with the toe joint raised, counts as down); pitch is the foot's rotation about y
    (positive: toe down); x is the foot's sole-frame position along the walking direction."""

    z_right_m: float
    z_left_m: float
    pitch_right_rad: float  # O_rlp
    pitch_left_rad: float  # O_llp
    toe_right_rad: float  # theta_1
    toe_left_rad: float  # theta_14
    x_right_m: float
    x_left_m: float


@dataclass
class _FootFlags:
    up: bool = False
    toe: bool = False
    heel: bool = False


class PhaseEstimator:
    """Stateful estimator; call :meth:`update` once per sample.  Starts in DSP-L (5.37)."""

    def __init__(self, thresholds: PhaseThresholds | None = None,
                 initial: SupportPhase = SupportPhase.DSP_L):
        self.thresholds = thresholds or PhaseThresholds()
        self.reset(initial)

    def reset(self, initial: SupportPhase = SupportPhase.DSP_L) -> None:
        self.phase = SupportPhase.parse(initial)
        self._flags = {"right": _FootFlags(), "left": _FootFlags()}
        # the rear foot of Init is the phase's letter (DSP-L: left)
        self._rear = self.phase.side
        self._candidate = self.phase
        self._count = 0

    def _update_foot(self, f: _FootFlags, z: float, pitch: float, toe: float) -> None:
        th = self.thresholds
        f.up = th.foot_up_m.update(f.up, z)
        if f.up:
            f.toe = f.heel = False
            return
        f.toe = th.toe_bent_rad.update(f.toe, abs(toe))
        f.heel = (not f.toe) and th.heel_only_rad.update(f.heel, -pitch)

    def propose(self, s: PhaseInputs) -> SupportPhase:
        """The phase the guards point at for this sample (before dwell filtering)."""
        fr, fl = self._flags["right"], self._flags["left"]
        self._update_foot(fr, s.z_right_m, s.pitch_right_rad, s.toe_right_rad)
        self._update_foot(fl, s.z_left_m, s.pitch_left_rad, s.toe_left_rad)
        m = self.thresholds.rear_margin_m
        if self._rear == "left" and s.x_left_m > s.x_right_m + m:
            self._rear = "right"
        elif self._rear == "right" and s.x_right_m > s.x_left_m + m:
            self._rear = "left"
        if fr.up and fl.up:
            return self.phase  # no support: hold
        if fr.up or fl.up:
            side = "left" if fr.up else "right"
            toe = (fl if fr.up else fr).toe
            return SupportPhase[f"SSP_{side[0].upper()}{'_T' if toe else ''}"]
        rear = self._rear
        rf, ff = (fl, fr) if rear == "left" else (fr, fl)
        suffix = ("_TH" if ff.heel else "_T") if rf.toe else ""
        return SupportPhase[f"DSP_{rear[0].upper()}{suffix}"]

    def update(self, s: PhaseInputs) -> SupportPhase:
        """Advance one sample; returns the (dwell-filtered) phase."""
        p = self.propose(s)
        if p is self.phase:
            self._candidate, self._count = p, 0
            return self.phase
        if p is self._candidate:
            self._count += 1
        else:
            self._candidate, self._count = p, 1
        if self._count >= self.thresholds.min_dwell:
            self.phase, self._count = p, 0
        return self.phase

    def run(self, samples) -> list[SupportPhase]:
        """Estimate the phase of every sample of a sequence of :class:`PhaseInputs`."""
        return [self.update(s) for s in samples]


def inputs_from_arrays(z_right_m, z_left_m, pitch_right_rad, pitch_left_rad, toe_right_rad,
                       toe_left_rad, x_right_m, x_left_m) -> list[PhaseInputs]:
    """Zip equal-length arrays into :class:`PhaseInputs` samples."""
    cols = [np.asarray(c, float) for c in (z_right_m, z_left_m, pitch_right_rad, pitch_left_rad,
                                           toe_right_rad, toe_left_rad, x_right_m, x_left_m)]
    n = cols[0].size
    if any(c.shape != (n,) for c in cols):
        raise ConfigError("phase inputs: all signals must be 1-D arrays of the same length")
    return [PhaseInputs(*(float(c[k]) for c in cols)) for k in range(n)]


def inputs_from_configuration(robot, q: np.ndarray) -> PhaseInputs:
    """The signals of eq. 5.38 from a Pinocchio configuration of a
    :class:`aaubot.kinematics.model.RobotModel` (world frame, ground at z = 0): lowest sole
    or toe-plate corner height, foot pitch (ZYX), toe angles theta_1 / theta_14 and the
    sole-frame x of each foot."""
    import pinocchio as pin

    from aaubot.robot.joints import Joint

    pin.framesForwardKinematics(robot.model, robot.data, q)
    foot = robot.desc.foot
    sole_c, toe_c = foot.sole_corners_m(), foot.toe_corners_m()
    out = {}
    for side in ("right", "left"):
        Mf = robot.data.oMf[robot.model.getFrameId(f"{side}_foot")]
        Mt = robot.data.oMf[robot.model.getFrameId(f"{side}_toe_link")]
        z = min(float((Mf.rotation @ sole_c.T).T[:, 2].min() + Mf.translation[2]),
                float((Mt.rotation @ toe_c.T).T[:, 2].min() + Mt.translation[2]))
        R = Mf.rotation
        pitch = float(np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0])))
        x = float(robot.data.oMf[robot.model.getFrameId(f"{side}_sole")].translation[0])
        out[side] = (z, pitch, x)
    theta = robot.seed_from_pin(q)
    return PhaseInputs(out["right"][0], out["left"][0], out["right"][1], out["left"][1],
                       float(theta[Joint.RIGHT_TOE.index]), float(theta[Joint.LEFT_TOE.index]),
                       out["right"][2], out["left"][2])


__all__ = ["Band", "PhaseEstimator", "PhaseInputs", "PhaseThresholds", "inputs_from_arrays",
           "inputs_from_configuration"]
