"""The joint table: seed numbering 1..19 (Tables 5.5 and K.1) with one name each.

Every joint vector in the package is an array of length 19 in this order (index = number - 1).
Use :class:`Joint` members instead of bare indices.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

from aaubot.errors import UnknownJoint


class Joint(IntEnum):
    """Seed joint numbers (Table 5.5 axes, Table K.1 names; SEED-NOTES.md)."""

    RIGHT_TOE = 1
    RIGHT_ANKLE_ROLL = 2
    RIGHT_ANKLE_PITCH = 3
    RIGHT_KNEE_PITCH = 4
    RIGHT_HIP_ROLL = 5
    RIGHT_HIP_PITCH = 6
    RIGHT_HIP_YAW = 7
    LEFT_HIP_YAW = 8
    LEFT_HIP_PITCH = 9
    LEFT_HIP_ROLL = 10
    LEFT_KNEE_PITCH = 11
    LEFT_ANKLE_PITCH = 12
    LEFT_ANKLE_ROLL = 13
    LEFT_TOE = 14
    WAIST_YAW = 15
    WAIST_ROLL = 16
    WAIST_PITCH = 17
    RIGHT_SHOULDER_PITCH = 18
    LEFT_SHOULDER_PITCH = 19

    @property
    def index(self) -> int:
        """Position of this joint in a 19-vector."""
        return int(self) - 1

    @property
    def joint_name(self) -> str:
        """snake_case name used in the model files, CSV headers and JSON."""
        return self.name.lower()

    @classmethod
    def parse(cls, key: int | str | Joint) -> Joint:
        """Look a joint up by number (1..19), seed name or snake_case name."""
        if isinstance(key, Joint):
            return key
        if isinstance(key, int | np.integer) or (isinstance(key, str) and key.isdigit()):
            number = int(key)
            if 1 <= number <= len(cls):
                return cls(number)
        elif isinstance(key, str):
            norm = key.strip().lower().replace("-", "_").replace(" ", "_")
            for j in cls:
                if j.joint_name == norm:
                    return j
        raise UnknownJoint(key, [f"{j.value}:{j.joint_name}" for j in cls])


N_JOINTS = len(Joint)
JOINT_NAMES: tuple[str, ...] = tuple(j.joint_name for j in Joint)

RIGHT_LEG = (Joint.RIGHT_ANKLE_ROLL, Joint.RIGHT_ANKLE_PITCH, Joint.RIGHT_KNEE_PITCH,
             Joint.RIGHT_HIP_ROLL, Joint.RIGHT_HIP_PITCH, Joint.RIGHT_HIP_YAW)
"""The six actuated right-leg joints, foot to pelvis (seed Table 5.6 order)."""
LEFT_LEG = (Joint.LEFT_HIP_YAW, Joint.LEFT_HIP_PITCH, Joint.LEFT_HIP_ROLL,
            Joint.LEFT_KNEE_PITCH, Joint.LEFT_ANKLE_PITCH, Joint.LEFT_ANKLE_ROLL)
"""The six actuated left-leg joints, pelvis to foot (seed Table 5.6 order)."""
WAIST = (Joint.WAIST_YAW, Joint.WAIST_ROLL, Joint.WAIST_PITCH)
ARMS = (Joint.RIGHT_SHOULDER_PITCH, Joint.LEFT_SHOULDER_PITCH)
TOES = (Joint.RIGHT_TOE, Joint.LEFT_TOE)
ACTUATED = tuple(j for j in Joint if j not in TOES)
"""The 17 actuated joints."""
DUAL_MOTOR = (Joint.RIGHT_ANKLE_PITCH, Joint.RIGHT_KNEE_PITCH, Joint.RIGHT_HIP_ROLL,
              Joint.LEFT_HIP_ROLL, Joint.LEFT_KNEE_PITCH, Joint.LEFT_ANKLE_PITCH)
"""Joints driven by two motors on one belt (seed Table 5.2)."""


def joint_vector(values: dict[int | str | Joint, float] | None = None,
                 default: float = 0.0) -> np.ndarray:
    """A 19-vector in seed order, filled from a mapping keyed by joint number or name."""
    q = np.full(N_JOINTS, float(default))
    for key, value in (values or {}).items():
        q[Joint.parse(key).index] = float(value)
    return q
