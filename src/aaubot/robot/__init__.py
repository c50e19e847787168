"""The robot description: joints, links, motors, sensors as typed data; URDF/MJCF export."""

from aaubot.robot.description import RobotDescription, default_description
from aaubot.robot.joints import JOINT_NAMES, N_JOINTS, Joint, joint_vector

__all__ = ["JOINT_NAMES", "N_JOINTS", "Joint", "RobotDescription", "default_description",
           "joint_vector"]
