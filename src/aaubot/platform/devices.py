"""The platform's device arguments (seed 4.4.2: device paths as arguments).

Five CAN buses ``--can N=<interface>:<channel>`` (python-can: ``pcan:PCAN_USBBUS1``,
``socketcan:can0``, ``aaubot-hub:127.0.0.1:<port>/<n>`` for the loopback hub), six FTS
amplifier ports ``--fts PORT`` (any order: the SW ID of Table 4.1 says which) and the IMU
port ``--imu PORT``; or ``--devices-file F``, the JSON ``platform emulate`` writes (keys
``can``, ``fts``, ``imu``; ``can_hub_token`` if the buses are the hub's).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from aaubot.errors import ConfigError

__all__ = ["DeviceArgs", "add_device_arguments", "devices_from_args"]


@dataclass(frozen=True)
class DeviceArgs:
    can: dict[int, str]
    fts: tuple[str, ...] = ()
    imu: str | None = None
    hub_token: str | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if sorted(self.can) != [1, 2, 3, 4, 5]:
            raise ConfigError(f"CAN buses {sorted(self.can)} given: the robot has five "
                              "(Table K.1); give --can N=<interface>:<channel> for N = 1..5")
        if len(self.fts) not in (0, 6):
            raise ConfigError(f"{len(self.fts)} FTS ports given: six amplifiers (Table 4.1)")


def add_device_arguments(p) -> None:
    p.add_argument("--can", action="append", default=[], metavar="N=IFACE:CHANNEL",
                   help="CAN bus N (1..5, Table K.1), e.g. 1=pcan:PCAN_USBBUS1 or "
                        "1=socketcan:can0 (x5)")
    p.add_argument("--fts", action="append", default=[], metavar="PORT",
                   help="an FTS amplifier's serial port, e.g. /dev/ttyUSB0 (x6, any order)")
    p.add_argument("--imu", default=None, metavar="PORT", help="the Xsens IMU's serial port")
    p.add_argument("--devices-file", type=Path, default=None, metavar="F",
                   help="JSON with the device arguments (keys can, fts, imu), e.g. the file "
                        "`aaubot platform emulate --devices-file F` writes")


def devices_from_args(args) -> DeviceArgs | None:
    """The device arguments of a command line; None when none were given."""
    from aaubot.platform.servers.canbus import parse_bus_specs

    given = bool(args.can or args.fts or args.imu)
    if args.devices_file is not None:
        if given:
            raise ConfigError("give either --devices-file or --can/--fts/--imu, not both")
        try:
            doc = json.loads(Path(args.devices_file).read_text(encoding="utf-8"))
        except OSError as exc:
            raise ConfigError(f"--devices-file {str(args.devices_file)!r}: "
                              f"{exc.strerror or exc}") from None
        except json.JSONDecodeError as exc:
            raise ConfigError(f"--devices-file {str(args.devices_file)!r}: not JSON: "
                              f"{exc}") from None
        if not isinstance(doc, dict) or not isinstance(doc.get("can"), dict):
            raise ConfigError(f"--devices-file {str(args.devices_file)!r}: expected an object "
                              "with keys can (bus number -> interface:channel), fts, imu")
        can = parse_bus_specs([f"{k}={v}" for k, v in doc["can"].items()])
        fts = doc.get("fts") or []
        if not isinstance(fts, list) or not all(isinstance(p, str) for p in fts):
            raise ConfigError("--devices-file: fts must be a list of port paths")
        imu = doc.get("imu")
        return DeviceArgs(can, tuple(fts), imu if isinstance(imu, str) else None,
                          doc.get("can_hub_token") or os.environ.get("AAUBOT_CAN_HUB_TOKEN"))
    if not given:
        return None
    return DeviceArgs(parse_bus_specs(args.can), tuple(args.fts), args.imu,
                      os.environ.get("AAUBOT_CAN_HUB_TOKEN"))
