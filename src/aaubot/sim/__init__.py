"""The virtual AAU-BOT1 in MuJoCo and its lockstep simulator interface.

Modules: :mod:`~aaubot.sim.amplifier` (EPOS emulation, MuJoCo-free), :mod:`~aaubot.sim.sensors`,
:mod:`~aaubot.sim.model` (MJCF variants), :mod:`~aaubot.sim.robot` (:class:`VirtualRobot`, a
RobotIO), :mod:`~aaubot.sim.scenarios` (verification), :mod:`~aaubot.sim.protocol`,
:mod:`~aaubot.sim.server` and :mod:`~aaubot.sim.client` (lockstep interface, seed 4.8).

Names are imported lazily so that ``import aaubot.sim`` costs nothing.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "SimClient": "aaubot.sim.client",
    "RemoteError": "aaubot.sim.protocol",
    "SimServer": "aaubot.sim.server",
    "VirtualRobot": "aaubot.sim.robot",
    "SimConfig": "aaubot.sim.robot",
    "PositionServo": "aaubot.sim.robot",
    "GroundTruth": "aaubot.sim.robot",
    "Amplifier": "aaubot.sim.amplifier",
    "AmplifierConfig": "aaubot.sim.amplifier",
    "SensorNoise": "aaubot.sim.sensors",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'aaubot.sim' has no attribute {name!r}")
