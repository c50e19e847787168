"""``aaubot platform probe``: look at the buses before anything is enabled.

On the device arguments of ``platform up`` (:mod:`aaubot.platform.devices`):

1. every CAN bus: NMT "enter pre-operational" to all nodes (a defined state: PDOs quiet,
   SDO answered; a node that boots later says so with its boot-up frame), then an SDO
   scan of node IDs 1..127 (upload of 0x1000 device type; ``canopen``'s scanner), then
   for every node that answered the SDO reads of 0x1000, 0x1008 (device name), 0x1018.1-4
   (identity: vendor, product, revision, serial) and 0x2003.1-2 (software and hardware
   version, EPOS firmware 14.35);
2. compare with Table K.1 (robot config): ``nodes_found`` (bus, node, motor, identity),
   ``missing`` (expected, on no bus), ``unexpected`` (not in the table), ``wrong_bus``
   (expected on another bus), ``identity_mismatch`` (not a maxon EPOS 70/10: vendor 0xFB,
   device name "EPOS", hardware version 0x641x);
3. every joint's potentiometer (0x207C.1 of its first amplifier, averaged as the homing
   does) as an angle through the config's calibration, and whether it lies in Table 5.3;
4. every FTS port: the Lorenz start-up (restart -> hello with its SW ID, SOSM start) and
   stop, checked against Table 4.1; the IMU port: the Xsens GoToConfig /
   SetOutputConfiguration / GoToMeasurement exchange, then stop.

Nothing is enabled: no control word, no NMT start.  Exit 0 when everything answered as
Table K.1 / 4.1 say, 1 otherwise (the document says what differs).
"""

from __future__ import annotations

import math
import time

from aaubot.errors import AaubotError, DeviceError

__all__ = ["MAXON_VENDOR_ID", "probe", "probe_can"]

MAXON_VENDOR_ID = 0x000000FB  # 0x1018.1 of every maxon EPOS (EDS)
EPOS_70_10_HARDWARE = 0x6410  # 0x2003.2 & 0xFFF0 (firmware 14.35, Table 86: 641x)
SCAN_WAIT_S = 0.5


def _read(node, index: int, sub: int | None = None):
    try:
        var = node.sdo[index] if sub is None else node.sdo[index][sub]
        return var.raw
    except Exception as exc:  # noqa: BLE001 - an unreadable object is reported, not fatal
        return f"error: {exc}"


def probe_can(devices, config) -> dict:
    """Scan the five buses; the CAN part of the probe document."""
    import canopen

    from aaubot.platform.can.od import load_object_dictionary
    from aaubot.platform.homing import read_potentiometers
    from aaubot.platform.servers.canbus import open_can_bus
    from aaubot.robot.description import default_description
    from aaubot.robot.joints import ACTUATED

    expected = {m.node_id: m for m in config.motors}
    found: list[dict] = []
    networks = {}
    buses = {}
    try:
        for number, spec in sorted(devices.can.items()):
            bus = open_can_bus(spec)
            buses[number] = bus
            net = canopen.Network(bus)
            net.notifier = _notifier(bus, net)
            networks[number] = net
            net.nmt.send_command(0x80)  # enter pre-operational, all nodes
            time.sleep(0.05)
            net.scanner.reset()
            net.scanner.search(127)
            time.sleep(SCAN_WAIT_S)
            for node_id in sorted(set(net.scanner.nodes)):
                node = canopen.RemoteNode(node_id, load_object_dictionary(node_id))
                node.sdo.RESPONSE_TIMEOUT = 0.3
                net.add_node(node)
                name = _read(node, 0x1008)
                doc = {"bus": number, "node_id": node_id,
                       "device_type": _hex(_read(node, 0x1000)), "device_name": name,
                       "vendor_id": _hex(_read(node, 0x1018, 1)),
                       "product_code": _hex(_read(node, 0x1018, 2)),
                       "revision": _hex(_read(node, 0x1018, 3)),
                       "serial": _hex(_read(node, 0x1018, 4)),
                       "software_version": _hex(_read(node, 0x2003, 1)),
                       "hardware_version": _hex(_read(node, 0x2003, 2))}
                m = expected.get(node_id)
                doc["motor"] = None if m is None else m.name
                doc["expected_bus"] = None if m is None else m.bus
                hw = _read(node, 0x2003, 2)
                doc["identity_ok"] = doc["vendor_id"] == f"0x{MAXON_VENDOR_ID:08X}" and \
                    isinstance(name, str) and name.startswith("EPOS") and \
                    isinstance(hw, int) and hw & 0xFFF0 == EPOS_70_10_HARDWARE
                found.append(doc)
        where = {(d["bus"], d["node_id"]) for d in found}
        seen_ids = {d["node_id"] for d in found}
        missing = [{"motor": m.name, "node_id": m.node_id, "bus": m.bus}
                   for m in config.motors if m.node_id not in seen_ids]
        unexpected = [{"bus": d["bus"], "node_id": d["node_id"]} for d in found
                      if d["motor"] is None]
        wrong_bus = [{"motor": d["motor"], "node_id": d["node_id"], "bus": d["bus"],
                      "expected_bus": d["expected_bus"]} for d in found
                     if d["motor"] is not None and d["bus"] != d["expected_bus"]]
        mismatch = [{"bus": d["bus"], "node_id": d["node_id"], "device_name": d["device_name"],
                     "vendor_id": d["vendor_id"]} for d in found if not d["identity_ok"]]
        # potentiometers of the joints whose first amplifier is where Table K.1 says
        desc = default_description()
        pots = []
        joints = [j for j in ACTUATED if (_first(config, j).bus, _first(config, j).node_id)
                  in where]

        def read_mv(j) -> float:
            m = _first(config, j)
            return float(networks[m.bus][m.node_id].sdo[0x207C][1].raw)

        readings = read_potentiometers(read_mv, config, joints) if joints else {}
        for j, r in readings.items():
            spec = desc.joint(j)
            pots.append({"joint": int(j), "name": j.joint_name, "code": round(r.code, 2),
                         "sigma_steps": round(r.sigma_steps, 2), "samples": r.samples,
                         "angle_deg": round(math.degrees(r.angle_rad), 3),
                         "in_table_5_3": bool(spec.lower_rad <= r.angle_rad <= spec.upper_rad),
                         "at_rail": r.at_rail})
        return {"nodes_found": found, "missing": missing, "unexpected": unexpected,
                "wrong_bus": wrong_bus, "identity_mismatch": mismatch,
                "potentiometers": pots}
    finally:
        for net in networks.values():
            try:
                net.notifier.stop(0.5)
            except Exception:  # noqa: BLE001
                pass
        for bus in buses.values():
            bus.shutdown()


def _first(config, joint):
    return min((m for m in config.motors if m.joint == joint), key=lambda m: m.unit)


def _hex(v):
    return f"0x{v:08X}" if isinstance(v, int) else v


def _notifier(bus, net):
    import can

    if callable(getattr(bus, "add_listener", None)):  # the hub's synchronous listeners
        bus.add_listener(lambda msg: net.notify(msg.arbitration_id, msg.data, msg.timestamp))

        class _Quiet:  # what canopen asks of a notifier
            exception = None

            def stop(self, timeout=None):
                return None

        return _Quiet()
    return can.Notifier(bus, net.listeners, 0.1)


def probe_serial(devices) -> dict:
    """Each FTS port's SW ID (Table 4.1) and the IMU's answer."""
    from aaubot.platform.serial.fts_layout import AMPLIFIERS
    from aaubot.platform.serial.lorenz_driver import FtsAmplifierDriver
    from aaubot.platform.serial.xsens_driver import XsensDriver

    known = {a.sw_id: a for a in AMPLIFIERS}
    fts = []
    for port in devices.fts:
        drv = FtsAmplifierDriver(port)
        try:
            drv.start()
            spec = known.get(drv.sw_id)
            fts.append({"port": port, "answered": True, "sw_id": drv.sw_id,
                        "in_table_4_1": spec is not None,
                        "foot": None if spec is None else spec.foot.name.lower()})
        except DeviceError as exc:
            fts.append({"port": port, "answered": False, "error": str(exc)})
        finally:
            drv.stop()
    ids = [d["sw_id"] for d in fts if d.get("answered")]
    imu = None
    if devices.imu:
        drv = XsensDriver(devices.imu)
        try:
            drv.start()
            imu = {"port": devices.imu, "answered": True}
        except DeviceError as exc:
            imu = {"port": devices.imu, "answered": False, "error": str(exc)}
        finally:
            drv.stop()
    return {"fts": fts, "fts_missing_sw_ids": sorted(set(known) - set(ids)),
            "fts_duplicate_sw_ids": sorted({i for i in ids if ids.count(i) > 1}), "imu": imu}


def probe(devices, config) -> dict:
    """The whole probe document; ``ok`` when it all matches the tables."""
    t0 = time.monotonic()
    doc = probe_can(devices, config)
    doc.update(probe_serial(devices))
    fts_ok = bool(devices.fts) and all(d.get("answered") and d.get("in_table_4_1")
                                       for d in doc["fts"]) and not doc["fts_missing_sw_ids"]
    imu_ok = doc["imu"] is not None and doc["imu"]["answered"]
    doc["ok"] = not (doc["missing"] or doc["unexpected"] or doc["wrong_bus"]
                     or doc["identity_mismatch"]) and fts_ok and imu_ok and \
        all(p["in_table_5_3"] and not p["at_rail"] for p in doc["potentiometers"])
    doc["duration_s"] = round(time.monotonic() - t0, 2)
    return doc


def register_probe(groups) -> None:
    from pathlib import Path

    from aaubot.platform.devices import add_device_arguments

    p = groups["platform"].add_parser(
        "probe", help="scan the CAN buses, FTS and IMU ports and compare with Table K.1 / "
                      "4.1 (enables nothing)",
        description=__doc__.split("\n\n")[1])
    add_device_arguments(p)
    p.add_argument("--robot-config", type=Path, default=None, metavar="TOML",
                   help="robot configuration (default: the checked-in robot.toml)")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(func=_cmd_probe)


def _cmd_probe(args) -> int:
    import json

    from aaubot.errors import ConfigError
    from aaubot.platform.config import load_config
    from aaubot.platform.devices import devices_from_args

    devices = devices_from_args(args)
    if devices is None:
        raise ConfigError("no devices given: --can N=<interface>:<channel> x5, --fts PORT "
                          "x6, --imu PORT, or --devices-file F")
    config = load_config(args.robot_config)
    if devices.hub_token:
        import os

        from aaubot.platform.can.hub import TOKEN_ENV

        os.environ[TOKEN_ENV] = devices.hub_token
    try:
        doc = probe(devices, config)
    except AaubotError:
        raise
    if args.json:
        print(json.dumps(doc))
    else:
        print(f"CAN: {len(doc['nodes_found'])} nodes answered; missing "
              f"{len(doc['missing'])}, unexpected {len(doc['unexpected'])}, wrong bus "
              f"{len(doc['wrong_bus'])}, identity mismatch {len(doc['identity_mismatch'])}")
        for d in doc["missing"] + doc["wrong_bus"] + doc["unexpected"]:
            print(f"  {d}")
        for p in doc["potentiometers"]:
            flag = "" if p["in_table_5_3"] and not p["at_rail"] else "  <-- outside Table 5.3"
            print(f"  joint {p['joint']:2d} {p['name']:22s} {p['angle_deg']:8.2f} deg "
                  f"(code {p['code']:.1f}){flag}")
        print(f"FTS: {sum(1 for d in doc['fts'] if d.get('answered'))} of {len(doc['fts'])} "
              f"answered; missing SW IDs {doc['fts_missing_sw_ids']}; IMU: "
              f"{'answered' if doc['imu'] and doc['imu']['answered'] else 'NO ANSWER'}")
        print("probe: OK" if doc["ok"] else "probe: differences found (see above)")
    return 0 if doc["ok"] else 1
