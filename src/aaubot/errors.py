"""The package's exceptions: one root, specific subclasses carrying what is needed to act."""

from __future__ import annotations


class AaubotError(Exception):
    """Root of every error raised on purpose by this package."""


class ConfigError(AaubotError, ValueError):
    """A configuration value, preset or CLI argument is malformed or out of range."""


class UnknownJoint(ConfigError, KeyError):
    """A joint name or number that the robot does not have."""

    def __init__(self, key: object, valid: list[str]):
        self.key = key
        self.valid = valid
        super().__init__(f"unknown joint {key!r}; valid joints: {', '.join(valid)}")

    def __str__(self) -> str:  # KeyError would otherwise repr() the message
        return self.args[0]


class JointLimitError(AaubotError, ValueError):
    """A joint angle outside its limit (seed Table 5.3)."""

    def __init__(self, joint_number: int, joint_name: str, value_rad: float,
                 lower_rad: float, upper_rad: float):
        import math

        self.joint_number = joint_number
        self.joint_name = joint_name
        self.value_rad = value_rad
        self.lower_rad = lower_rad
        self.upper_rad = upper_rad
        side = "upper" if value_rad > upper_rad else "lower"
        super().__init__(
            f"joint {joint_number} ({joint_name}) = {math.degrees(value_rad):.4f} deg violates its "
            f"{side} limit [{math.degrees(lower_rad):.1f}, {math.degrees(upper_rad):.1f}] deg "
            "(seed Table 5.3)"
        )


class UnreachableError(AaubotError, ValueError):
    """An inverse-kinematics target that no joint configuration reaches."""

    def __init__(self, what: str, detail: str):
        self.what = what
        self.detail = detail
        super().__init__(f"{what} is out of reach: {detail}")


class ProtocolError(AaubotError):
    """A malformed frame or byte sequence on a device link; keeps the offending bytes."""

    def __init__(self, message: str, data: bytes = b"", offset: int | None = None):
        self.data = bytes(data)
        self.offset = offset
        where = f" at offset {offset}" if offset is not None else ""
        shown = self.data[:32].hex(" ")
        super().__init__(f"{message}{where}" + (f" (bytes: {shown})" if data else ""))


class DeviceError(AaubotError):
    """A device is missing, silent or in fault."""
