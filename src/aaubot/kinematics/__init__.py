"""Forward kinematics (Pinocchio), CoM/GCoM/ZMP, support polygons and the closed-form IK."""

from aaubot.kinematics.ik import IKResult, IKStatus, InverseKinematics
from aaubot.kinematics.model import RobotModel, default_model, world_poses

__all__ = ["IKResult", "IKStatus", "InverseKinematics", "RobotModel", "default_model",
           "world_poses"]
