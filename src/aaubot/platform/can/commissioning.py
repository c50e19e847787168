"""What the driver writes into every EPOS before the run (pre-operational, by SDO).

The regulator parameters live in the amplifier, not in the controller: position loop
0x60FB (seed Table 7.1), velocity loop 0x60F9 (the seed gives none, V2), following-error
window 0x6065 (seed 7.5, "2000 ticks").  The in-process virtual robot's amplifier
emulation (:mod:`aaubot.sim.amplifier`) takes the same parameters in SI / seed units from
its :class:`~aaubot.sim.amplifier.AmplifierConfig`; :func:`commissioning_from_amplifier`
turns those into the integers the objects hold, so that the emulated EPOS loops behind the
platform equal the in-process ones, and :func:`position_gains_si` /
:func:`velocity_gains_si` go back (the emulation applies what was commissioned).

Units of the integers:

* 0x60FB.1-3 P, I, D in the units of seed Table 7.1 (mA per k_SP k_s qc, ...), 0x60FB.4
  K_omega in uA/(rad/s), 0x60FB.5 K_alpha in uA/(rad/s^2): the table's own numbers;
* 0x60F9.1 P in mA/(rad/s), 0x60F9.2 I in mA/rad, motor side (deviation P3: the firmware
  says only "depend on hardware").

A value that the integer objects cannot hold exactly is refused with the offending key
(the platform must not silently run other gains than the simulation it is compared with).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, replace

from aaubot.errors import ConfigError
from aaubot.platform.can.epos_emulator import PositionRegulatorGains, VelocityRegulatorGains

__all__ = ["Commissioning", "commissioning_from_amplifier", "position_gains_si",
           "velocity_gains_si"]

_INT16_MAX = 32767
_UINT16_MAX = 65535
# Table 7.1's scaling factors, fixed in the EPOS firmware (k_SP, k_SI, k_SD, k_s)
_FIRMWARE_SCALING = {"p_scaling": 4.0, "i_scaling": 32.0, "d_scaling": 1.0,
                     "encoder_scaling": 2.0}


@dataclass(frozen=True)
class Commissioning:
    """The SDO commissioning values of every amplifier (EPOS integer units)."""

    position_gains: PositionRegulatorGains = field(default_factory=lambda: PositionRegulatorGains(
        100, 10, 200, 1600, 1000))  # seed Table 7.1
    velocity_gains: VelocityRegulatorGains = field(default_factory=VelocityRegulatorGains)
    max_following_error_qc: int = 2000  # 0x6065, seed 7.5

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> Commissioning:
        try:
            d = json.loads(text)
            return cls(PositionRegulatorGains(**d["position_gains"]),
                       VelocityRegulatorGains(**d["velocity_gains"]),
                       int(d["max_following_error_qc"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"commissioning JSON {text[:80]!r}: {exc}") from None


def _whole(value: float, key: str, limit: int) -> int:
    n = round(value)
    if not (math.isfinite(value) and abs(value - n) <= 1e-9 * max(1.0, abs(value))
            and 0 <= n <= limit):
        raise ConfigError(f"{key} = {value:g} cannot be commissioned: the EPOS object takes "
                          f"a whole number 0..{limit}")
    return int(n)


def commissioning_from_amplifier(amp) -> Commissioning:
    """The commissioning of an :class:`~aaubot.sim.amplifier.AmplifierConfig`:
    0x60FB = its position gains as Table 7.1 numbers, 0x60F9 = its velocity PI in mA/(rad/s)
    and mA/rad (P3), 0x6065 = its following-error window."""
    g = amp.position_gains
    for name, value in _FIRMWARE_SCALING.items():
        if getattr(g, name) != value:
            raise ConfigError(f"position_gains.{name} = {getattr(g, name):g}: the EPOS fixes "
                              f"it at {value:g} (seed Table 7.1); only the gains are "
                              "commissioned")
    pos = PositionRegulatorGains(
        _whole(g.p_gain, "position_gains.p_gain (0x60FB.1)", _INT16_MAX),
        _whole(g.i_gain, "position_gains.i_gain (0x60FB.2)", _INT16_MAX),
        _whole(g.d_gain, "position_gains.d_gain (0x60FB.3)", _INT16_MAX),
        _whole(g.velocity_ff_ua_per_rad_s, "position_gains.velocity_ff_ua_per_rad_s "
               "(0x60FB.4)", _UINT16_MAX),
        _whole(g.acceleration_ff_ua_per_rad_s2, "position_gains.acceleration_ff_ua_per_rad_s2"
               " (0x60FB.5)", _UINT16_MAX))
    v = amp.velocity_gains
    vel = VelocityRegulatorGains(
        _whole(1e3 * v.kp_a_per_rad_s, "velocity kp in mA/(rad/s) (0x60F9.1)", _INT16_MAX),
        _whole(1e3 * v.ki_a_per_rad, "velocity ki in mA/rad (0x60F9.2)", _INT16_MAX))
    window = _whole(amp.max_following_error_qc, "max_following_error_qc (0x6065)", 2**32 - 1)
    return Commissioning(pos, vel, window)


def position_gains_si(base, gains: PositionRegulatorGains):
    """The :class:`~aaubot.sim.amplifier.PositionGains` that 0x60FB = ``gains`` means, with
    the scaling factors of ``base`` (an existing ``PositionGains``)."""
    return replace(base, p_gain=float(gains.kp), i_gain=float(gains.ki),
                   d_gain=float(gains.kd),
                   velocity_ff_ua_per_rad_s=float(gains.velocity_feedforward),
                   acceleration_ff_ua_per_rad_s2=float(gains.acceleration_feedforward))


def velocity_gains_si(gains: VelocityRegulatorGains):
    """The :class:`~aaubot.sim.amplifier.VelocityGains` that 0x60F9 = ``gains`` means (P3)."""
    from aaubot.sim.amplifier import VelocityGains

    return VelocityGains(gains.kp_ma_per_rad_s / 1e3, gains.ki_ma_per_rad / 1e3)
