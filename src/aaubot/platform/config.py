"""The robot configuration file (TOML): wiring, motor signs, potentiometer calibration.

``aaubot platform up``, ``platform probe`` and ``calibrate pots`` read one checked-in file,
``src/aaubot/platform/robot.toml`` (the seed's values; :func:`default_config` writes it and a
test keeps the two equal).  It holds

* ``[[motor]]`` x 23: motor index (Table K.1 "Output #" - 1), joint (seed number), unit
  (1 or 2), CAN bus, node ID (Table K.1) and the motor's sign (+1: a positive motor turn
  moves the joint in the seed's positive direction, deviation C5);
* ``[[potentiometer]]`` x 17 (one per actuated joint, read on the analog input 1 of the
  joint's first amplifier, seed 3.5): the ADC code at joint angle 0 (``zero_code``) and
  the joint's degrees per ADC step (``deg_per_step``; seed eq. 3.2: (95 + 5) deg over 2^10
  steps = 0.0977 deg, deviation C6).  Joint angle (seed eq. 3.2 inverted):

      theta_deg = (code - zero_code) * deg_per_step,   code = mV / (5000 / 1024)

* ``[homing]``: the averaging window, the outlier rule and the plausibility limits of the
  start-up homing (:mod:`aaubot.platform.homing`);
* ``[watch]``: the encoder-potentiometer watch's noise and drift allowances (the band).

:func:`load_config` validates everything and names the offending entry.  The driver's
wiring is :mod:`aaubot.robot.wiring` (Table K.1): a file that moves a node or reverses a
motor is refused (the driver has no remapping yet; docs/platform.md).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

from aaubot.errors import ConfigError
from aaubot.robot.joints import ACTUATED, Joint
from aaubot.robot.wiring import MOTORS_BY_INDEX, N_MOTORS

__all__ = ["DEFAULT_CONFIG_PATH", "HomingSettings", "MotorEntry", "PotCalibration",
           "RobotConfig", "WatchSettings", "default_config", "load_config"]

DEFAULT_CONFIG_PATH = Path(__file__).with_name("robot.toml")
ADC_MV_PER_STEP = 5000.0 / 1024.0  # EPOS analog input, firmware 10.1 (4.88 mV / step)
SEED_DEG_PER_STEP = (95.0 + 5.0) / 1024.0  # seed eq. 3.2 (deviation C6)
SEED_ZERO_CODE = 512.0  # mid-scale at joint angle 0 (C6)
CONFIG_VERSION = 1


@dataclass(frozen=True)
class MotorEntry:
    """One amplifier of Table K.1."""

    index: int
    joint: Joint
    unit: int
    bus: int
    node_id: int
    sign: int = 1

    @property
    def name(self) -> str:
        return MOTORS_BY_INDEX[self.index].name


@dataclass(frozen=True)
class PotCalibration:
    """One joint's potentiometer: theta_deg = (code - zero_code) * deg_per_step."""

    joint: Joint
    zero_code: float = SEED_ZERO_CODE
    deg_per_step: float = SEED_DEG_PER_STEP

    def __post_init__(self) -> None:
        if not (math.isfinite(self.zero_code) and 0.0 <= self.zero_code <= 1023.0):
            raise ConfigError(f"potentiometer of joint {int(self.joint)} "
                              f"({self.joint.joint_name}): zero_code {self.zero_code!r} "
                              "outside the 10-bit range 0..1023")
        if not (math.isfinite(self.deg_per_step) and 0.01 <= abs(self.deg_per_step) <= 1.0):
            raise ConfigError(f"potentiometer of joint {int(self.joint)} "
                              f"({self.joint.joint_name}): deg_per_step {self.deg_per_step!r} "
                              "outside 0.01..1 deg (seed eq. 3.2: 0.098)")

    def angle_rad(self, code: float) -> float:
        return math.radians((code - self.zero_code) * self.deg_per_step)

    def angle_rad_of_mv(self, mv: float) -> float:
        return self.angle_rad(mv / ADC_MV_PER_STEP)

    def code_of_angle(self, theta_rad: float) -> float:
        return self.zero_code + math.degrees(theta_rad) / self.deg_per_step


@dataclass(frozen=True)
class HomingSettings:
    """Start-up homing (:mod:`aaubot.platform.homing`).

    ``window_s``: potentiometer readings are taken for this long per joint, at least
    ``min_samples``; outliers: readings farther than ``mad_k`` scaled median absolute
    deviations (1.4826 MAD = sigma for Gaussian noise) from the median are dropped;
    implausible: a reading at a rail (code <= ``rail_codes`` or >= 1023 - ``rail_codes``:
    a broken wire or a shorted wiper) or a spread (robust sigma) above ``max_sigma_steps``."""

    window_s: float = 0.2
    min_samples: int = 8
    mad_k: float = 3.5
    rail_codes: int = 2
    max_sigma_steps: float = 8.0

    def __post_init__(self) -> None:
        if not (0.0 < self.window_s <= 10.0 and 3 <= self.min_samples <= 1000
                and self.mad_k > 0 and 0 <= self.rail_codes < 100
                and self.max_sigma_steps > 0):
            raise ConfigError(f"[homing] settings out of range: {self}")


@dataclass(frozen=True)
class WatchSettings:
    """The encoder-potentiometer watch (layer 2) and the potentiometer range (layer 3).

    The disagreement d = theta_pot - theta_encoder is averaged over ``window_cycles`` cycles;
    the band (deg) of joint j at angle theta:

        band = k_sigma * sigma_steps * deg_per_step / sqrt(window_cycles)   (noise of the mean)
               + 0.5 * deg_per_step                                        (quantisation)
               + drift_allowance_deg                                       (drift, ch. 9)
               + gain_allowance * |theta|                                  (residual gain error)

    Layer 3: the averaged potentiometer angle outside Table 5.3 widened by the first two
    terms (what the noise alone can put outside) is an emergency stop."""

    window_cycles: int = 25
    sigma_steps: float = 1.5
    k_sigma: float = 5.0
    drift_allowance_deg: float = 2.0
    gain_allowance: float = 0.02

    def __post_init__(self) -> None:
        if not (1 <= self.window_cycles <= 10_000 and self.sigma_steps >= 0
                and self.k_sigma > 0 and self.drift_allowance_deg >= 0
                and 0 <= self.gain_allowance < 1):
            raise ConfigError(f"[watch] settings out of range: {self}")

    def noise_deg(self, deg_per_step: float) -> float:
        return (self.k_sigma * self.sigma_steps / math.sqrt(self.window_cycles) + 0.5) \
            * abs(deg_per_step)

    def band_deg(self, deg_per_step: float, theta_rad: float) -> float:
        return self.noise_deg(deg_per_step) + self.drift_allowance_deg \
            + self.gain_allowance * abs(math.degrees(theta_rad))


@dataclass(frozen=True)
class RobotConfig:
    """The validated robot configuration."""

    motors: tuple[MotorEntry, ...]
    potentiometers: dict[Joint, PotCalibration]
    homing: HomingSettings = field(default_factory=HomingSettings)
    watch: WatchSettings = field(default_factory=WatchSettings)
    source: str = "<built-in>"

    def pot(self, joint: Joint) -> PotCalibration:
        return self.potentiometers[joint]

    def with_potentiometers(self, pots: dict[Joint, PotCalibration]) -> RobotConfig:
        return replace(self, potentiometers={**self.potentiometers, **pots})

    def to_toml(self) -> str:
        lines = ["# AAU-BOT1 robot configuration (aaubot platform up / probe, calibrate pots).",
                 "# Wiring: seed Table K.1; signs: deviation C5; potentiometers: seed 3.5,",
                 "# eq. 3.2 (theta_deg = (code - zero_code) * deg_per_step; C6).",
                 f"version = {CONFIG_VERSION}", ""]
        h, w = self.homing, self.watch
        lines += ["[homing]", f"window_s = {h.window_s!r}", f"min_samples = {h.min_samples}",
                  f"mad_k = {h.mad_k!r}", f"rail_codes = {h.rail_codes}",
                  f"max_sigma_steps = {h.max_sigma_steps!r}", "",
                  "[watch]", f"window_cycles = {w.window_cycles}",
                  f"sigma_steps = {w.sigma_steps!r}", f"k_sigma = {w.k_sigma!r}",
                  f"drift_allowance_deg = {w.drift_allowance_deg!r}",
                  f"gain_allowance = {w.gain_allowance!r}", ""]
        for m in self.motors:
            lines += ["[[motor]]", f"index = {m.index}",
                      f'name = "{m.name}"', f"joint = {int(m.joint)}", f"unit = {m.unit}",
                      f"bus = {m.bus}", f"node_id = {m.node_id}", f"sign = {m.sign}", ""]
        for j in ACTUATED:
            p = self.potentiometers[j]
            lines += ["[[potentiometer]]", f"joint = {int(j)}", f'name = "{j.joint_name}"',
                      f"zero_code = {p.zero_code!r}", f"deg_per_step = {p.deg_per_step!r}", ""]
        return "\n".join(lines)


def default_config() -> RobotConfig:
    """The seed's values: Table K.1 wiring, every sign +1 (C5), potentiometers at eq. 3.2."""
    motors = tuple(MotorEntry(m.index, m.joint, m.unit, m.can_bus, m.node_id)
                   for m in MOTORS_BY_INDEX)
    return RobotConfig(motors, {j: PotCalibration(j) for j in ACTUATED})


def _number(table: dict, key: str, where: str, kind=float):
    if key not in table:
        raise ConfigError(f"{where}: missing key {key!r}")
    v = table[key]
    if kind is int and (isinstance(v, bool) or not isinstance(v, int)):
        raise ConfigError(f"{where}: {key} = {v!r} must be an integer")
    if kind is float and (isinstance(v, bool) or not isinstance(v, int | float)):
        raise ConfigError(f"{where}: {key} = {v!r} must be a number")
    return kind(v)


def _settings(cls, table: dict, name: str):
    known = cls.__dataclass_fields__
    unknown = set(table) - set(known)
    if unknown:
        raise ConfigError(f"[{name}]: unknown keys {sorted(unknown)}; known: {sorted(known)}")
    kinds = {k: (int if f.type in ("int", int) else float) for k, f in known.items()}
    return cls(**{k: _number(table, k, f"[{name}]", kinds[k]) for k in table})


def load_config(path: str | Path | None = None) -> RobotConfig:
    """Read and validate a robot configuration (default: the checked-in ``robot.toml``)."""
    path = Path(path) if path is not None else DEFAULT_CONFIG_PATH
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"robot config {str(path)!r}: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"robot config {str(path)!r}: not TOML: {exc}") from None
    where = f"robot config {str(path)!r}"
    if data.get("version") != CONFIG_VERSION:
        raise ConfigError(f"{where}: version {data.get('version')!r}, expected {CONFIG_VERSION}")
    unknown = set(data) - {"version", "homing", "watch", "motor", "potentiometer"}
    if unknown:
        raise ConfigError(f"{where}: unknown keys {sorted(unknown)}")
    motors = []
    for k, t in enumerate(data.get("motor", [])):
        w = f"{where} [[motor]] #{k + 1}"
        idx = _number(t, "index", w, int)
        if not 0 <= idx < N_MOTORS:
            raise ConfigError(f"{w}: index {idx} outside 0..{N_MOTORS - 1}")
        try:
            joint = Joint(_number(t, "joint", w, int))
        except ValueError:
            raise ConfigError(f"{w}: joint {t['joint']!r} is not a seed joint 1..19") from None
        sign = _number(t, "sign", w, int)
        if sign not in (1, -1):
            raise ConfigError(f"{w}: sign {sign} must be +1 or -1")
        entry = MotorEntry(idx, joint, _number(t, "unit", w, int), _number(t, "bus", w, int),
                           _number(t, "node_id", w, int), sign)
        code = MOTORS_BY_INDEX[idx]
        if (entry.joint, entry.unit, entry.bus, entry.node_id) != \
                (code.joint, code.unit, code.can_bus, code.node_id):
            raise ConfigError(
                f"{w}: motor {idx} ({code.name}) is joint {int(entry.joint)} unit {entry.unit} "
                f"node {entry.node_id:#04x} on bus {entry.bus}; Table K.1 (the driver's "
                f"wiring) has joint {int(code.joint)} unit {code.unit} node "
                f"{code.node_id:#04x} on bus {code.can_bus}")
        if sign != 1:
            raise ConfigError(f"{w}: motor {code.name} sign -1: the driver applies +1 to "
                              "every motor (deviation C5); reversed motors are not supported")
        motors.append(entry)
    if sorted(m.index for m in motors) != list(range(N_MOTORS)):
        raise ConfigError(f"{where}: needs exactly one [[motor]] per index 0..{N_MOTORS - 1} "
                          f"(Table K.1), got {len(motors)}")
    pots: dict[Joint, PotCalibration] = {}
    for k, t in enumerate(data.get("potentiometer", [])):
        w = f"{where} [[potentiometer]] #{k + 1}"
        try:
            joint = Joint(_number(t, "joint", w, int))
        except ValueError:
            raise ConfigError(f"{w}: joint {t['joint']!r} is not a seed joint") from None
        if joint not in ACTUATED:
            raise ConfigError(f"{w}: joint {int(joint)} ({joint.joint_name}) has no "
                              "potentiometer (passive toe)")
        if joint in pots:
            raise ConfigError(f"{w}: joint {int(joint)} given twice")
        pots[joint] = PotCalibration(joint, _number(t, "zero_code", w),
                                     _number(t, "deg_per_step", w))
    missing = [j for j in ACTUATED if j not in pots]
    if missing:
        raise ConfigError(f"{where}: no [[potentiometer]] for joints "
                          f"{', '.join(f'{int(j)} ({j.joint_name})' for j in missing)}")
    return RobotConfig(tuple(sorted(motors, key=lambda m: m.index)), pots,
                       _settings(HomingSettings, data.get("homing", {}), "homing"),
                       _settings(WatchSettings, data.get("watch", {}), "watch"), str(path))
