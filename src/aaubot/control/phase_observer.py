"""Phase observer of seed eq. 7.42: the support phase from the FTS, foot pitch and toe angles.

Per foot, three booleans, each with a hysteresis band (``on`` > ``off``; deviation K6 -- the
seed's epsilons were "determined experimentally" and never printed):

* loaded:   F_z > eps_1 (right) / eps_2 (left), the FTS normal force;
* pitched:  |O_xlp| > eps_3 / eps_4, the foot's pitch in the world (body-state estimate);
* on toe:   |theta_1| > eps_5 / |theta_14| > eps_6, the toe angle (measured, or inferred
            from the foot pitch, :mod:`aaubot.control.estimation`).

Eq. 7.42 then reads, with the rear foot from ``x_r < x_l`` (decided with a margin and held
while the feet are side by side):

* one foot loaded -> SSP-<that foot>, ``-T`` when it stands on its toe (q1..q4);
* both loaded -> DSP-<rear foot> (q5, q6), ``-T`` when the rear foot stands on its toe
  (q7, q8), ``-TH`` when in addition the front foot is pitched toe-up on its heel (q9, q10);
* no foot loaded -> the last phase is held.

The DSP phases are named after the *rear* foot, the project's convention
(:mod:`aaubot.dynamics.phases`, the gait planner's labels); eq. 7.42 as printed pairs
``x_r < x_l`` with q5 = DSP-L, i.e. names them after the front foot (K6).  A new phase must
be proposed ``min_dwell`` ticks in a row before it is taken.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aaubot.control.estimation import BodyState
from aaubot.dynamics.phase_estimator import Band
from aaubot.dynamics.phases import SupportPhase


@dataclass(frozen=True)
class PhaseObserverConfig:
    load_n: Band = Band(60.0, 30.0)
    pitch_rad: Band = Band(np.radians(4.0), np.radians(2.0))
    toe_rad: Band = Band(np.radians(4.0), np.radians(2.0))
    rear_margin_m: float = 0.02
    min_dwell: int = 3

    @classmethod
    def from_dict(cls, d: dict) -> PhaseObserverConfig:
        deg = np.radians
        return cls(Band(float(d["load_on_n"]), float(d["load_off_n"])),
                   Band(deg(float(d["pitch_on_deg"])), deg(float(d["pitch_off_deg"]))),
                   Band(deg(float(d["toe_on_deg"])), deg(float(d["toe_off_deg"]))),
                   float(d["rear_margin_m"]), int(d["min_dwell_ticks"]))


class PhaseObserver:
    """Stateful: the per-foot booleans, the rear foot, the phase and its dwell counter."""

    def __init__(self, config: PhaseObserverConfig | None = None,
                 initial: SupportPhase = SupportPhase.DSP_L):
        self.config = config or PhaseObserverConfig()
        self.reset(initial)

    def reset(self, initial: SupportPhase = SupportPhase.DSP_L) -> None:
        self.phase = SupportPhase.parse(initial)
        self._flags = {s: {"loaded": True, "pitched": False, "toe": False}
                       for s in ("right", "left")}
        self._rear = self.phase.side
        self._candidate = self.phase
        self._count = 0

    def propose(self, body: BodyState) -> SupportPhase:
        c = self.config
        for side, f in self._flags.items():
            foot = body.feet[side]
            f["loaded"] = c.load_n.update(f["loaded"], foot.fz_n)
            f["pitched"] = c.pitch_rad.update(f["pitched"], abs(foot.pitch_rad))
            f["toe"] = f["loaded"] and c.toe_rad.update(f["toe"], abs(foot.toe_rad))
        xr = body.feet["right"].sole_position_m[0]
        xl = body.feet["left"].sole_position_m[0]
        if self._rear == "left" and xl > xr + c.rear_margin_m:
            self._rear = "right"
        elif self._rear == "right" and xr > xl + c.rear_margin_m:
            self._rear = "left"
        fr, fl = self._flags["right"], self._flags["left"]
        if not fr["loaded"] and not fl["loaded"]:
            return self.phase
        if fr["loaded"] != fl["loaded"]:
            side = "right" if fr["loaded"] else "left"
            toe = self._flags[side]["toe"]
            return SupportPhase[f"SSP_{side[0].upper()}{'_T' if toe else ''}"]
        rear = self._rear
        front = "left" if rear == "right" else "right"
        rf, ff = self._flags[rear], self._flags[front]
        heel = ff["pitched"] and body.feet[front].pitch_rad < 0 and not ff["toe"]
        suffix = ("_TH" if heel else "_T") if rf["toe"] else ""
        return SupportPhase[f"DSP_{rear[0].upper()}{suffix}"]

    def update(self, body: BodyState) -> SupportPhase:
        p = self.propose(body)
        if p is self.phase:
            self._candidate, self._count = p, 0
        elif p is self._candidate:
            self._count += 1
        else:
            self._candidate, self._count = p, 1
        if p is not self.phase and self._count >= self.config.min_dwell:
            self.phase, self._count = p, 0
        return self.phase


__all__ = ["PhaseObserver", "PhaseObserverConfig"]
