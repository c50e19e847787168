"""The emulated robot's configuration, serialised for the stand-in robot process.

A walk configures its virtual robot with a :class:`~aaubot.sim.robot.SimConfig` (seed,
noise, amplifier parameters, servo, model variant), optionally a modified
:class:`~aaubot.robot.description.RobotDescription` (``--set sim.mass_scale=...``) and the
floor friction.  :class:`SimSpec` carries all three to the stand-in (``platform emulate
--sim-spec``) as JSON, so the robot behind the platform is the robot the in-process run
simulates.

The codec is generic over frozen dataclasses: fields are written by name and read back
with their type hints (nested dataclasses, Enums, ``X | None``, ``tuple[T, ...]``, fixed
tuples, bool/int/float/str).  Python's float repr round-trips exactly through JSON.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from dataclasses import dataclass
from enum import Enum
from functools import cache

from aaubot.errors import ConfigError

__all__ = ["SimSpec", "decode", "encode"]


def encode(value):
    """A JSON-able tree of a dataclass / Enum / tuple / scalar value."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: encode(getattr(value, f.name)) for f in dataclasses.fields(value)
                if f.init}
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, tuple | list):
        return [encode(v) for v in value]
    if value is None or isinstance(value, bool | int | float | str):
        return value
    raise TypeError(f"cannot serialise {type(value).__name__} value {value!r}")


@cache
def _hints(cls) -> dict:
    return typing.get_type_hints(cls)


def decode(tp, data):
    """Rebuild a value of type ``tp`` from :func:`encode`'s tree."""
    origin = typing.get_origin(tp)
    if origin is typing.Union or origin is types.UnionType:
        args = typing.get_args(tp)
        if data is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return decode(a, data)
            except (TypeError, ValueError, KeyError) as exc:
                errors.append(exc)
        raise ValueError(f"{data!r} fits none of {args}: {errors}")
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(decode(args[0], v) for v in data)
        if len(args) != len(data):
            raise ValueError(f"{data!r}: expected {len(args)} items")
        return tuple(decode(a, v) for a, v in zip(args, data, strict=True))
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if not isinstance(data, dict):
            raise TypeError(f"{tp.__name__}: expected an object, got {data!r}")
        hints = _hints(tp)
        return tp(**{k: decode(hints[k], v) for k, v in data.items()})
    if isinstance(tp, type) and issubclass(tp, Enum):
        return tp(data)
    if tp is float:
        return float(data)
    if tp is typing.Any:
        return data
    if isinstance(tp, type) and isinstance(data, tp):
        return data
    raise TypeError(f"cannot read {data!r} as {tp}")


@dataclass(frozen=True)
class SimSpec:
    """The virtual robot of one run: ``config`` (SimConfig), ``desc`` (RobotDescription or
    None = the nominal one), ``floor_friction`` (Coulomb coefficient of floor and feet, None
    = the model's)."""

    config: object  # aaubot.sim.robot.SimConfig
    desc: object | None = None  # aaubot.robot.description.RobotDescription
    floor_friction: float | None = None

    def to_json(self) -> str:
        return json.dumps({"config": encode(self.config),
                           "desc": None if self.desc is None else encode(self.desc),
                           "floor_friction": self.floor_friction})

    @classmethod
    def from_json(cls, text: str) -> SimSpec:
        from aaubot.robot.description import RobotDescription
        from aaubot.sim.robot import SimConfig

        try:
            d = json.loads(text)
            config = decode(SimConfig, d["config"])
            desc = None if d.get("desc") is None else decode(RobotDescription, d["desc"])
            mu = d.get("floor_friction")
            return cls(config, desc, None if mu is None else float(mu))
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"simulator specification: {exc}") from None

    def build_robot(self, q0_rad=None):
        """The :class:`~aaubot.sim.robot.VirtualRobot` this spec describes, with the floor
        friction applied as the walk applies it (``aaubot.walk.config.apply_floor_friction``)."""
        from aaubot.sim.robot import VirtualRobot

        robot = VirtualRobot(self.config, q0_rad, desc=self.desc)
        if self.floor_friction is not None:
            from aaubot.walk.config import apply_floor_friction

            apply_floor_friction(robot, self.floor_friction)
        return robot
