"""The small robot-I/O interface between the controllers and a robot (virtual or real)."""

from aaubot.robotio.interface import (
    AmplifierMode,
    CommandSet,
    ImuSample,
    RobotIO,
    SensorSnapshot,
    Wrench,
)

__all__ = ["AmplifierMode", "CommandSet", "ImuSample", "RobotIO", "SensorSnapshot", "Wrench"]
