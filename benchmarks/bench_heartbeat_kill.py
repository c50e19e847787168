"""How long after a SIGKILL of the CAN server are all amplifiers off?  (issue 13; not a test)

Starts the platform on a stand-in robot (what ``aaubot platform up --emulate`` runs:
:class:`~aaubot.platform.standin.EmulatedPlatform`, the hardware path), waits until the CAN
server cycles, kills it with SIGKILL and polls the stand-in's amplifiers' power stages
(``EmulatedPlatform.emulation()``: its view over its control channel, about a millisecond
per poll) until none is enabled; prints the time from the kill to the last amplifier off,
per repetition, as JSON.
The figure to compare with is the heartbeat consumer time (``HEARTBEAT_CONSUMER_MS``) minus
up to one producer period (the last heartbeat precedes the kill) plus the consumer's check
interval (5 ms).

    nice -n 10 .venv/bin/python benchmarks/bench_heartbeat_kill.py --repeat 3
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time


def once() -> dict:
    from aaubot.platform.can.epos_driver import HEARTBEAT_CONSUMER_MS, HEARTBEAT_PRODUCER_MS
    from aaubot.platform.robotio import PlatformConfig
    from aaubot.platform.servers.supervisor import ServerRole
    from aaubot.platform.standin import EmulatedPlatform

    handle = EmulatedPlatform.start(PlatformConfig(lockstep=False))
    try:
        can = next(c for c in handle.platform.children if c.role == ServerRole.CAN)
        t_kill = time.monotonic()
        os.kill(can.proc.pid, signal.SIGKILL)
        off_s = None
        view = {}
        while time.monotonic() - t_kill < 10.0:
            view = handle.emulation()
            if not any(view["drive_enabled"] & view["node_present"]):
                off_s = time.monotonic() - t_kill
                break
    finally:
        report = handle.close()
    return {"kill_to_all_off_ms": None if off_s is None else round(off_s * 1e3, 1),
            "consumer_ms": HEARTBEAT_CONSUMER_MS, "producer_ms": HEARTBEAT_PRODUCER_MS,
            "heartbeat_disables": int(sum(view.get("heartbeat_disables", []))),
            "amplifiers_enabled_at_exit": len((report or {}).get(
                "amplifiers_enabled_at_exit", []) or [])}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    runs = [once() for _ in range(args.repeat)]
    print(json.dumps({"runs": runs, "host": f"{os.cpu_count()} CPUs, load "
                      f"{os.getloadavg()[0]:.1f}"}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
