"""The 23 motors and their amplifiers: node IDs and CAN buses (seed Table K.1).

A dual-motor joint's second amplifier has node ID = first + 19 (Table K.1 note).  Motor
index 0..22 is the position in :data:`MOTORS_BY_INDEX` (= the seed's "Output #" - 1).
"""

from __future__ import annotations

from dataclasses import dataclass

from aaubot.robot.joints import ACTUATED, DUAL_MOTOR, Joint


@dataclass(frozen=True)
class MotorSlot:
    """One motor with its EPOS amplifier."""

    index: int  # 0..22, seed Table K.1 "Output #" - 1
    joint: Joint
    unit: int  # 1 or 2 (second motor of a dual joint)
    node_id: int  # CANopen node ID, Table K.1
    can_bus: int  # 1..5, Table K.1

    @property
    def name(self) -> str:
        return f"{self.joint.joint_name}_{self.unit}" if self.joint in DUAL_MOTOR \
            else self.joint.joint_name


# Table K.1: joint -> CAN bus.
CAN_BUS_OF_JOINT: dict[Joint, int] = {
    Joint.RIGHT_ANKLE_ROLL: 5, Joint.RIGHT_ANKLE_PITCH: 5, Joint.RIGHT_KNEE_PITCH: 5,
    Joint.RIGHT_HIP_ROLL: 3, Joint.RIGHT_HIP_PITCH: 3, Joint.RIGHT_HIP_YAW: 3,
    Joint.LEFT_HIP_YAW: 2, Joint.LEFT_HIP_PITCH: 2, Joint.LEFT_HIP_ROLL: 2,
    Joint.LEFT_KNEE_PITCH: 4, Joint.LEFT_ANKLE_PITCH: 4, Joint.LEFT_ANKLE_ROLL: 4,
    Joint.WAIST_YAW: 1, Joint.WAIST_ROLL: 1, Joint.WAIST_PITCH: 1,
    Joint.RIGHT_SHOULDER_PITCH: 3, Joint.LEFT_SHOULDER_PITCH: 2,
}
N_CAN_BUSES = 5
SECOND_NODE_OFFSET = 19


def _motors() -> tuple[MotorSlot, ...]:
    first = [MotorSlot(i, j, 1, int(j), CAN_BUS_OF_JOINT[j]) for i, j in enumerate(ACTUATED)]
    second = [MotorSlot(len(first) + k, j, 2, int(j) + SECOND_NODE_OFFSET, CAN_BUS_OF_JOINT[j])
              for k, j in enumerate(DUAL_MOTOR)]
    return tuple(first + second)


MOTORS_BY_INDEX: tuple[MotorSlot, ...] = _motors()
N_MOTORS = len(MOTORS_BY_INDEX)
assert N_MOTORS == 23


def motors_of_joint(joint: Joint) -> tuple[MotorSlot, ...]:
    return tuple(m for m in MOTORS_BY_INDEX if m.joint == joint)


def motor_by_node(node_id: int) -> MotorSlot:
    for m in MOTORS_BY_INDEX:
        if m.node_id == node_id:
            return m
    raise KeyError(f"no amplifier with node ID {node_id:#x}")
