"""Which Lorenz amplifier measures which bridge (seed Table 4.1, 3.6.2, eq. 3.6).

Each FTS has three I-beams with a shear and a bending bridge each; one two-channel
amplifier per I-beam, shear on channel A, bending on channel B (seed 4.7.1).  The foot's
bridge vector (eq. 3.6) is ``[vb1 vs1 vb2 vs2 vb3 vs3]``: amplifier of I-beam k gives
``vs_k`` = channel A and ``vb_k`` = channel B.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum

import numpy as np

__all__ = ["Foot", "AmplifierSpec", "AMPLIFIERS", "amplifier_by_sw_id", "foot_amplifiers",
           "bridge_vector", "channel_indices"]


class Foot(Enum):
    LEFT = "left"
    RIGHT = "right"


@dataclass(frozen=True)
class AmplifierSpec:
    """One row of Table 4.1: hardware ID, software ID, foot, I-beam (bridge) number."""

    hw_id: int
    sw_id: int
    foot: Foot
    beam: int   # 1..3: measures vs_beam on channel A and vb_beam on channel B

    def __post_init__(self) -> None:
        if self.beam not in (1, 2, 3):
            raise ValueError(f"I-beam number {self.beam} not in 1..3")
        if not 0 < self.sw_id < 256 or self.sw_id == 0x02:
            raise ValueError(f"SW ID {self.sw_id} must be a byte other than 0 and 2 "
                             "(Table 4.1 footnote: 2 is the STX byte)")


AMPLIFIERS: tuple[AmplifierSpec, ...] = (
    AmplifierSpec(14729, 1, Foot.LEFT, 1),
    AmplifierSpec(14730, 7, Foot.LEFT, 2),   # SW ID 7, not 2 (Table 4.1 footnote)
    AmplifierSpec(14692, 3, Foot.LEFT, 3),   # the amplifier the seed found defect (App. H)
    AmplifierSpec(14690, 4, Foot.RIGHT, 1),
    AmplifierSpec(14691, 5, Foot.RIGHT, 2),
    AmplifierSpec(14693, 6, Foot.RIGHT, 3),
)
"""Seed Table 4.1."""


def amplifier_by_sw_id(sw_id: int) -> AmplifierSpec:
    for spec in AMPLIFIERS:
        if spec.sw_id == sw_id:
            return spec
    raise KeyError(f"no amplifier with SW ID {sw_id} in Table 4.1 "
                   f"(known: {', '.join(str(a.sw_id) for a in AMPLIFIERS)})")


def foot_amplifiers(foot: Foot) -> tuple[AmplifierSpec, ...]:
    """The three amplifiers of a foot, by I-beam 1, 2, 3."""
    return tuple(sorted((a for a in AMPLIFIERS if a.foot is foot), key=lambda a: a.beam))


def channel_indices(beam: int) -> tuple[int, int]:
    """Indices of (channel A = vs_beam, channel B = vb_beam) in the eq. 3.6 vector."""
    return 2 * (beam - 1) + 1, 2 * (beam - 1)


def bridge_vector(channels_by_beam: Mapping[int, tuple[float, float]]) -> np.ndarray:
    """eq. 3.6 vector [vb1 vs1 vb2 vs2 vb3 vs3] from {beam: (channel A, channel B)}."""
    v = np.full(6, np.nan)
    for beam, (a, b) in channels_by_beam.items():
        ia, ib = channel_indices(beam)
        v[ia] = a
        v[ib] = b
    return v
