"""Opening a CAN bus from a device argument (seed 4.4.2: device paths as arguments).

``<interface>:<channel>`` for any python-can interface, e.g. ``pcan:PCAN_USBBUS1`` (the
seed's PEAK adapters), ``socketcan:can0``, ``virtual:aaubot-1`` (python-can's in-process
bus: both ends must live in one process), or ``hub:127.0.0.1:<port>/<bus>`` for bus
``<bus>`` of the multi-process loopback hub (:mod:`aaubot.platform.can.hub`; the stand-in
robot, ``aaubot platform emulate``, hosts it).  The hub is also a python-can interface of its
own, ``aaubot-hub`` (registered at import here and as the ``can.interface`` entry
point of the package): ``aaubot-hub:127.0.0.1:<port>/<bus>`` opens it through
``can.Bus(interface="aaubot-hub", channel="<port>/<bus>")``, the call that opens
``pcan:PCAN_USBBUS1`` (the stand-in robot of ``platform emulate`` writes these specs).
The hub's token comes from the environment (``AAUBOT_CAN_HUB_TOKEN``).
A spec that does not open stops start-up with a :class:`DeviceError` naming it.
"""

from __future__ import annotations

import importlib.util

import can

from aaubot.errors import ConfigError, DeviceError

__all__ = ["HUB_INTERFACE", "open_can_bus", "parse_bus_specs", "hub_available"]

HUB_INTERFACE = "aaubot-hub"
"""The loopback hub's python-can interface name."""


def _register_hub_interface() -> None:
    """The package's ``can.interface`` entry point registers the hub with python-can when
    the package is installed; a tree run from its sources (PYTHONPATH) registers it here,
    the way python-can itself builds its table of interfaces from the entry points."""
    import can.interfaces
    import can.util

    if HUB_INTERFACE in can.util.VALID_INTERFACES:
        return
    can.interfaces.BACKENDS[HUB_INTERFACE] = ("aaubot.platform.can.hub", "HubCanBus")
    valid = frozenset(sorted(can.interfaces.BACKENDS))
    can.interfaces.VALID_INTERFACES = valid
    can.util.VALID_INTERFACES = valid


def hub_available() -> bool:
    """Whether the multi-process loopback CAN transport is installed."""
    return importlib.util.find_spec("aaubot.platform.can.hub") is not None


def open_can_bus(spec: str) -> can.BusABC:
    interface, sep, channel = spec.partition(":")
    if not sep or not interface or not channel:
        raise ConfigError(f"CAN bus {spec!r}: expected <interface>:<channel>, e.g. "
                          "pcan:PCAN_USBBUS1 or virtual:aaubot-1")
    if interface in ("hub", HUB_INTERFACE):
        if not hub_available():
            raise DeviceError(f"CAN bus {spec!r}: the loopback hub transport "
                              "(aaubot.platform.can.hub) is not installed")
        from aaubot.platform.can.hub import HubCanBus

        host, _, rest = channel.rpartition(":")
        if host not in ("", "127.0.0.1", "localhost"):
            raise ConfigError(f"CAN bus {spec!r}: the hub listens on 127.0.0.1 only")
        try:
            # the driver's side: one FIFO transmitter (a USB-CAN adapter), frames
            # delivered to its synchronous listeners (no recv queue)
            if interface == "hub":
                return HubCanBus(rest, name="driver", fifo=True, queue_messages=False)
            _register_hub_interface()
            return can.Bus(interface=HUB_INTERFACE, channel=rest, name="driver", fifo=True,
                           queue_messages=False)
        except (OSError, can.CanError, ValueError) as exc:
            raise DeviceError(f"cannot open CAN bus {spec!r}: {exc}") from None
    try:
        return can.Bus(interface=interface, channel=channel, receive_own_messages=False)
    except (OSError, can.CanError, ValueError, ImportError, NotImplementedError) as exc:
        raise DeviceError(f"cannot open CAN bus {spec!r}: {exc}") from None


def parse_bus_specs(items: list[str]) -> dict[int, str]:
    """``["1=pcan:PCAN_USBBUS1", ...]`` -> {1: "pcan:PCAN_USBBUS1", ...} (buses 1..5,
    seed Table K.1)."""
    out: dict[int, str] = {}
    for item in items:
        number, sep, spec = item.partition("=")
        if not sep or not number.strip().isdigit() or not 1 <= int(number) <= 5:
            raise ConfigError(f"CAN bus argument {item!r}: expected N=<interface>:<channel> "
                              "with N in 1..5 (Table K.1)")
        if int(number) in out:
            raise ConfigError(f"CAN bus {number} given twice")
        out[int(number)] = spec
    return out
