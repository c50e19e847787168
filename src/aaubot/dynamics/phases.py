"""Support phases q1..q10 of the seed's hybrid automaton (seed eq. 5.35, section 5.6).

The seed names each phase after the foot that carries the robot ("L"/"R"), with "-T"
for standing on the toe only and "-TH" for toe and heel (heel strike of the front foot)
in double support. In the double-support phases the letter names the *rear* foot, the one
the kinematic chain starts from (seed eq. 5.38: DSP-L has x_r < x_l ... is chosen with
the chain rooted in the left foot; see docs/dynamics.md).

Usage::

    SupportPhase.parse("DSP-L") is SupportPhase.DSP_L
    SupportPhase.parse("q5") is SupportPhase.DSP_L
    SupportPhase.DSP_L.seed_name == "DSP-L"; SupportPhase.DSP_L.seed_index == 5
"""

from __future__ import annotations

from enum import Enum

from aaubot.errors import ConfigError


class SupportPhase(Enum):
    """Discrete state q_n of the hybrid automaton H (seed eq. 5.34-5.35).

    The value is the seed's index n of q_n.
    """

    SSP_L = 1  # q1: single support, left foot
    SSP_R = 2  # q2: single support, right foot
    SSP_L_T = 3  # q3: single support, left toe only
    SSP_R_T = 4  # q4: single support, right toe only
    DSP_L = 5  # q5: double support, left
    DSP_R = 6  # q6: double support, right
    DSP_L_T = 7  # q7: double support, left toe
    DSP_R_T = 8  # q8: double support, right toe
    DSP_L_TH = 9  # q9: double support, toe and heel, left
    DSP_R_TH = 10  # q10: double support, toe and heel, right

    @property
    def seed_index(self) -> int:
        """n of q_n in seed eq. 5.35."""
        return int(self.value)

    @property
    def seed_name(self) -> str:
        """The seed's spelling, e.g. ``"DSP-L"`` or ``"SSP-R-T"`` (eq. 5.35)."""
        return self.name.replace("_", "-")

    @property
    def is_double_support(self) -> bool:
        """True for the DSP phases q5..q10."""
        return self.name.startswith("DSP")

    @property
    def side(self) -> str:
        """``"left"`` or ``"right"``: the foot the phase is named after (the support /
        chain-root foot of seed 5.4-5.5)."""
        return "left" if self.name.split("_")[1] == "L" else "right"

    @property
    def toe_only(self) -> bool:
        """True where the named foot stands on its toe only (``-T`` phases q3, q4, q7, q8)."""
        return self.name.endswith("_T")

    @classmethod
    def parse(cls, text: str | int | SupportPhase) -> SupportPhase:
        """Parse ``"DSP-L"``, ``"dsp_l"``, ``"DSP_L"``, ``"q5"``, ``5`` or a member.

        Raises ConfigError naming the bad text and the accepted names.
        """
        if isinstance(text, cls):
            return text
        if isinstance(text, int) and not isinstance(text, bool):
            try:
                return cls(text)
            except ValueError:
                pass
        else:
            key = str(text).strip().upper().replace("-", "_")
            if key.startswith("Q") and key[1:].isdigit():
                try:
                    return cls(int(key[1:]))
                except ValueError:
                    pass
            elif key in cls.__members__:
                return cls.__members__[key]
        names = ", ".join(f"{p.seed_name} (q{p.seed_index})" for p in cls)
        raise ConfigError(f"unknown support phase {text!r}; expected one of: {names}")

    def __str__(self) -> str:
        return self.seed_name
