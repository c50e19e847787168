"""The watchdog: which device is silent, and when the platform must go to its safe state.

Seed 4.4.2: sensor server 2 counts loops since each device's last data and prints a
message past a threshold; after 5 s without data it terminates.  Here every server keeps
one health record per device in the shared memory (:data:`DEVICE_SLOTS`), and

* :class:`MissCounter` turns "did the device deliver this cycle?" into a health (OK,
  SILENT after one miss, FAILED after ``fail_after`` consecutive misses) and a rate;
* :func:`serial_health` maps a serial driver's state onto the same scale;
* :func:`platform_problems` reads every record and lists the devices that force the safe
  state (FAILED or DISCONNECTED, among the enabled measurements): the CAN server then
  disables every amplifier; the supervisor prints the same report.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from aaubot.platform.shm.layout import (
    DEVICE_DTYPE,
    DEVICE_SLOTS,
    DeviceHealth,
    DeviceKind,
    Measurement,
    Segment,
)
from aaubot.robot.wiring import MOTORS_BY_INDEX

__all__ = ["MissCounter", "serial_health", "device_name", "platform_problems", "Problem",
           "write_device"]

_BAD = (DeviceHealth.FAILED, DeviceHealth.DISCONNECTED)


def device_name(kind: DeviceKind, index: int) -> str:
    if kind is DeviceKind.EPOS:
        m = MOTORS_BY_INDEX[index]
        return f"EPOS {m.node_id:#04x} ({m.name}, bus {m.can_bus})"
    if kind is DeviceKind.FTS:
        from aaubot.platform.serial.fts_layout import AMPLIFIERS

        a = AMPLIFIERS[index]
        return f"FTS amplifier SW ID {a.sw_id} ({a.foot.value} foot, I-beam {a.beam})"
    return "IMU"


class MissCounter:
    """Per-device consecutive misses and a sample rate over a sliding window."""

    def __init__(self, n: int, fail_after: int, window_s: float = 1.0):
        self.misses = np.zeros(n, dtype=np.int64)
        self.samples = np.zeros(n, dtype=np.int64)
        self.lost = np.zeros(n, dtype=np.int64)
        self.last_ns = np.zeros(n, dtype=np.int64)
        self.fail_after = fail_after
        self.window_s = window_s
        self._window_start = time.monotonic()
        self._window_samples = np.zeros(n, dtype=np.int64)
        self.rate_hz = np.zeros(n)

    def update(self, delivered: np.ndarray, active: np.ndarray | None = None) -> None:
        delivered = np.asarray(delivered, dtype=bool)
        now_ns = time.monotonic_ns()
        self.misses[delivered] = 0
        self.misses[~delivered] += 1
        self.samples[delivered] += 1
        self.lost[~delivered] += 1
        self.last_ns[delivered] = now_ns
        self._window_samples[delivered] += 1
        if active is not None:
            self.misses[~active] = 0
        now = now_ns * 1e-9
        if now - self._window_start >= self.window_s:
            self.rate_hz = self._window_samples / (now - self._window_start)
            self._window_samples[:] = 0
            self._window_start = now

    def health(self, k: int) -> DeviceHealth:
        if self.samples[k] == 0 and self.misses[k] == 0:
            return DeviceHealth.UNKNOWN
        if self.misses[k] >= self.fail_after:
            return DeviceHealth.FAILED
        if self.misses[k] > 0:
            return DeviceHealth.SILENT
        return DeviceHealth.OK


def serial_health(state) -> DeviceHealth:
    """A serial driver's :class:`~aaubot.platform.serial.driver.DriverState` as health."""
    from aaubot.platform.serial.driver import DriverState

    return {DriverState.STREAMING: DeviceHealth.OK, DriverState.SILENT: DeviceHealth.SILENT,
            DriverState.FAILED: DeviceHealth.FAILED,
            DriverState.DISCONNECTED: DeviceHealth.DISCONNECTED}.get(state,
                                                                      DeviceHealth.UNKNOWN)


def write_device(segment: Segment, slot: int, health: DeviceHealth, samples: int, lost: int,
                 last_ns: int, rate_hz: float) -> None:
    rec = np.zeros(1, DEVICE_DTYPE)[0]
    rec["samples"] = samples
    rec["lost"] = lost
    rec["last_ns"] = last_ns
    rec["rate_hz"] = rate_hz
    rec["health"] = int(health)
    segment.write("devices", rec, slot)


@dataclass(frozen=True)
class Problem:
    kind: DeviceKind
    index: int
    health: DeviceHealth

    def __str__(self) -> str:
        return f"{device_name(self.kind, self.index)} {self.health.name.lower()}"


def _required(kind: DeviceKind, index: int, enable: np.ndarray) -> bool:
    if kind is DeviceKind.EPOS:
        return True
    if kind is DeviceKind.IMU:
        return bool(enable[Measurement.IMU])
    from aaubot.platform.serial.fts_layout import AMPLIFIERS, Foot

    m = Measurement.FTS_RIGHT if AMPLIFIERS[index].foot is Foot.RIGHT else Measurement.FTS_LEFT
    return bool(enable[m])


def platform_problems(segment: Segment, kinds: tuple[DeviceKind, ...] = tuple(DeviceKind)) \
        -> list[Problem]:
    """Devices of the enabled measurements that are FAILED or DISCONNECTED."""
    enable = segment.read("flags")["enable"]
    out = []
    for slot, (kind, index) in enumerate(DEVICE_SLOTS):
        if kind not in kinds or not _required(kind, index, enable):
            continue
        health = DeviceHealth(int(segment.read("devices", slot)["health"]))
        if health in _BAD:
            out.append(Problem(kind, index, health))
    return out
