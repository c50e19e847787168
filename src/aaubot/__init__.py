"""AAU-BOT1: models, gait, control, virtual robot and platform drivers.

Layers, in the direction of flow (see docs/architecture.md):
robot description -> kinematics/dynamics -> gait -> control -> robot I/O -> sim | platform.
"""

__version__ = "0.1.0"
