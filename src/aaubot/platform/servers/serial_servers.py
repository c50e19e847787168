"""Sensor server 2 (six Lorenz FTS amplifiers on RS485, seed 4.4) and the IMU server.

Both are the seed's sensor-server loop on the serial helper's drivers
(:mod:`aaubot.platform.serial`): device paths are program arguments; a path that does not
open, or a device that does not answer its start-up handshake, stops start-up with a
message naming the path (seed 4.4.3: "the program can not start if the paths for the
device file are not correct").  Running, every loop publishes each device's newest
sample and its watchdog health (the drivers' own silence/give-up timers, seed 4.4.2's
loop counter and 5 s limit) into the shared memory.

The FTS server combines the three amplifiers of a foot into the foot's wrench through
the calibration (eq. 3.4 with offset).  Which amplifier is which comes from the SW ID in
its hello telegram (Table 4.1), not from the order of the paths.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import threading
import time

import numpy as np

from aaubot.errors import AaubotError, DeviceError
from aaubot.platform.servers.watchdog import serial_health, write_device
from aaubot.platform.shm.layout import (
    FTS_DTYPE,
    IMU_DTYPE,
    SERVER_DTYPE,
    DeviceHealth,
    DeviceKind,
    Segment,
    ServerRole,
    ServerState,
    device_slot,
)

__all__ = ["FtsServer", "ImuServer", "main_fts", "main_imu", "serial_timers"]

log = logging.getLogger(__name__)


def serial_timers(segment: Segment) -> dict:
    """The drivers' silence timers for this platform (seed 4.4.2: silent, give up after
    5 s; foot wrench only from frames younger than 50 ms).

    Emulated devices run on the model clock (M5, M7): they are quiet while the emulation
    waits (before the CAN server's first cycle; in lockstep whenever the controller
    thinks), so the give-up is 30 s; in lockstep wall-clock age says nothing about a
    frame (the emulation waits for the servers instead), so silence is reported after
    2 s and the foot wrench takes the newest frames whatever their age.  An unplugged
    port is DISCONNECTED at once in every case."""
    flags = segment.read("flags")
    if flags["lockstep"]:  # a stand-in robot (`up --lockstep`, `--emulate` walks)
        return {"watchdog_timeout_s": 2.0, "give_up_after_s": 30.0, "foot_max_age_s": None}
    return {"watchdog_timeout_s": 0.05, "give_up_after_s": 5.0, "foot_max_age_s": 0.05}


class _SerialServer:
    role: ServerRole
    loop_period_s = 0.001
    REFRESH_S = 0.01  # full publication at least this often (ages, health, rates)

    def __init__(self, segment: Segment):
        self.segment = segment
        self.loops = 0
        self._stop = threading.Event()
        self.rate_hz = 0.0
        self._rate_t0 = time.monotonic()
        self._rate_n = 0
        self.message = "starting"

    def status(self, state: ServerState) -> None:
        rec = np.zeros(1, SERVER_DTYPE)[0]
        rec["pid"] = os.getpid()
        rec["heartbeat_ns"] = time.monotonic_ns()
        rec["loops"] = self.loops
        rec["rate_hz"] = self.rate_hz
        rec["state"] = int(state)
        rec["message"] = self.message.encode()[:159]
        self.segment.write("servers", rec, self.role)

    def publish(self) -> None:
        raise NotImplementedError

    def device_rate(self, slot: int, samples: int) -> float:
        """Samples per second of one device over the last ~1 s."""
        now = time.monotonic()
        rates = self.__dict__.setdefault("_rates", {})
        t0, n0, rate = rates.get(slot, (now, samples, 0.0))
        if now - t0 >= 1.0:
            rate = (samples - n0) / (now - t0)
            t0, n0 = now, samples
        rates[slot] = (t0, n0, rate)
        return rate

    def progress(self) -> tuple:
        """What the drivers have done (cheap); the records are rebuilt when it changes."""
        raise NotImplementedError

    def republish(self) -> None:
        """The unchanged records written again (a publication without new data: a lockstep
        CAN server counts publications, :meth:`CanServer._await_serial`)."""
        raise NotImplementedError

    def run(self) -> None:
        """Publish every ``loop_period_s``: the whole records when a driver's sample count or
        state changed or ``REFRESH_S`` passed (health, rates), else the unchanged records
        (rebuilding six devices' records at 1 kHz cost a third of a core: 24 ms CPU per
        lockstep cycle of 79 ms)."""
        last_status = 0.0
        last_full = 0.0
        seen = None
        while not self._stop.is_set():
            now = time.monotonic()
            progress = self.progress()
            if progress != seen or now - last_full >= self.REFRESH_S:
                self.publish()
                seen, last_full = progress, now
            else:
                self.republish()
            self.loops += 1
            self._rate_n += 1
            now = time.monotonic()
            if now - self._rate_t0 >= 1.0:
                self.rate_hz = self._rate_n / (now - self._rate_t0)
                self._rate_t0, self._rate_n = now, 0
            if now - last_status > 0.05:
                self.status(ServerState.RUNNING)
                last_status = now
            self._stop.wait(self.loop_period_s)

    def stop(self) -> None:
        self._stop.set()


def _start_driver(driver) -> DeviceError | None:
    try:
        driver.start()  # DeviceError names the port
    except DeviceError as exc:
        return exc
    return None


class FtsServer(_SerialServer):
    """Sensor server 2: the six FTS amplifiers (any order of ``ports``)."""

    role = ServerRole.RS485

    def __init__(self, segment: Segment, ports: list[str], calibration=None,
                 watchdog_timeout_s: float = 0.05, give_up_after_s: float = 5.0,
                 foot_max_age_s: float | None = 0.05):
        from aaubot.platform.calibration import ThreeBeamSensor
        from aaubot.platform.serial.fts_layout import AMPLIFIERS, Foot
        from aaubot.platform.serial.lorenz_driver import FtsAmplifierDriver, FtsFootReader

        super().__init__(segment)
        self.status(ServerState.STARTING)
        self.foot_max_age_s = foot_max_age_s
        self.calibration = calibration or ThreeBeamSensor().calibration()
        self.drivers = [FtsAmplifierDriver(port, watchdog_timeout_s=watchdog_timeout_s,
                                           give_up_after_s=give_up_after_s) for port in ports]
        try:
            # the six handshakes at once (each waits ~0.13 s for its amplifier's replies:
            # 0.8 s one after the other); the first port's DeviceError in port order
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(max_workers=max(1, len(self.drivers))) as pool:
                errors = list(pool.map(_start_driver, self.drivers))
            failed = [e for e in errors if e is not None]
            if failed:
                raise failed[0]
            self.slot_of = {}
            for d in self.drivers:
                if d.spec is None:
                    raise DeviceError(f"FTS amplifier on {d.port} reports SW ID {d.sw_id}, "
                                      "which is not in Table 4.1")
                k = AMPLIFIERS.index(d.spec)
                if k in self.slot_of.values():
                    raise DeviceError(f"two ports answer as FTS amplifier SW ID {d.sw_id}")
                self.slot_of[id(d)] = k
            self.feet = {}
            for foot, idx in ((Foot.RIGHT, 0), (Foot.LEFT, 1)):
                mine = [d for d in self.drivers if d.spec.foot is foot]
                if mine:
                    self.feet[idx] = FtsFootReader(foot, mine, self.calibration)
        except BaseException:
            self.close()
            raise
        for d in self.drivers:
            d.start_thread()
        self.value = np.zeros(1, FTS_DTYPE)[0]
        self.message = f"{len(self.drivers)} FTS amplifiers streaming"

    def publish(self) -> None:
        v = self.value
        problem = None  # the message says what is wrong now, or that all stream again
        for d in self.drivers:
            k = self.slot_of[id(d)]
            st = d.status()
            r = d.latest()
            amp = v["amplifier"][k]
            if r is not None:
                amp["sequence"] = st.samples
                amp["stamp_ns"] = int(r.received_s * 1e9)
                amp["shear_counts"] = r.shear_counts
                amp["bending_counts"] = r.bending_counts
                amp["sw_id"] = r.sw_id
                amp["counter"] = r.counter
            health = serial_health(st.state)
            if health is not DeviceHealth.OK and problem is None:
                problem = st.last_error or f"FTS {d.port}: {st.state.value}"
            slot = device_slot(DeviceKind.FTS, k)
            write_device(self.segment, slot, health, st.samples, st.lost_samples,
                         0 if r is None else int(r.received_s * 1e9),
                         self.device_rate(slot, st.samples))
        self.message = problem or f"{len(self.drivers)} FTS amplifiers streaming"
        for idx, reader in self.feet.items():
            foot = v["foot"][idx]
            w = reader.wrench(max_age_s=self.foot_max_age_s)
            if w is None:
                foot["valid"] = 0
            else:
                foot["valid"] = 1
                foot["sequence"] += 1
                foot["stamp_ns"] = time.monotonic_ns()
                foot["wrench"][:3] = w.force_n
                foot["wrench"][3:] = w.moment_nm
        self.segment.write("fts", v)

    def progress(self) -> tuple:
        return tuple(d.progress() for d in self.drivers)

    def republish(self) -> None:
        self.segment.write("fts", self.value)

    def close(self) -> None:
        for d in self.drivers:  # all reader threads end together, then each port closes
            d.request_stop()
        for d in self.drivers:
            d.stop()


class ImuServer(_SerialServer):
    """Sensor server 3: the Xsens MTi (the seed's unfinished part, 4.4)."""

    role = ServerRole.IMU
    loop_period_s = 0.001  # (2 ms before: a lockstep cycle waits for two publications)

    def __init__(self, segment: Segment, port: str, watchdog_timeout_s: float = 0.05,
                 give_up_after_s: float = 5.0, foot_max_age_s: float | None = None):
        from aaubot.platform.serial.xsens_driver import XsensDriver

        del foot_max_age_s  # the IMU has no feet (one set of timers for both servers)
        super().__init__(segment)
        self.status(ServerState.STARTING)
        self.driver = XsensDriver(port, watchdog_timeout_s=watchdog_timeout_s,
                                  give_up_after_s=give_up_after_s)
        self.driver.start()
        self.driver.start_thread()
        self.value = np.zeros(1, IMU_DTYPE)[0]
        self.message = "IMU streaming"

    def publish(self) -> None:
        st = self.driver.status()
        r = self.driver.latest()
        v = self.value
        if r is not None:
            s = r.data.as_imu_sample()
            v["sequence"] = st.samples
            v["stamp_ns"] = int(r.received_s * 1e9)
            v["orientation_wxyz"] = s.orientation_wxyz
            v["rate_of_turn_rad_s"] = s.rate_of_turn_rad_s
            v["acceleration_m_s2"] = s.acceleration_m_s2
            v["packet_counter"] = r.data.packet_counter or 0
        health = serial_health(st.state)
        v["valid"] = r is not None and health is DeviceHealth.OK
        self.message = "IMU streaming" if health is DeviceHealth.OK else (
            st.last_error or f"IMU: {st.state.value}")
        self.segment.write("imu", v)
        slot = device_slot(DeviceKind.IMU, 0)
        write_device(self.segment, slot, health, st.samples, st.lost_samples,
                     0 if r is None else int(r.received_s * 1e9),
                     self.device_rate(slot, st.samples))

    def progress(self) -> tuple:
        return self.driver.progress()

    def republish(self) -> None:
        self.segment.write("imu", self.value)

    def close(self) -> None:
        self.driver.stop()


AFTER_CAN_TIMEOUT_S = 300.0
_AFTER_CAN_HELP = ("open the ports only once the platform's CAN server has configured and "
                   "homed the amplifiers (started together with it: the imports overlap its "
                   "start-up)")


def can_server_up(seg: Segment) -> bool:
    """The CAN server has configured (and homed) the amplifiers, or stopped trying."""
    rec = seg.read("servers", ServerRole.CAN)
    state = ServerState(int(rec["state"]))
    if int(rec["pid"]) <= 0:
        return False
    return state is ServerState.STOPPED or (
        state in (ServerState.RUNNING, ServerState.FAULT)
        and b"starting" not in bytes(rec["message"]))


def _serve(server_factory, role: ServerRole, what: str, args) -> int:
    logging.basicConfig(level=logging.ERROR, format=f"{what}: %(message)s")
    try:
        seg = Segment.attach(args.shm)
    except AaubotError as exc:
        print(f"{what}: error: {exc}", file=sys.stderr, flush=True)
        return 2
    if args.after_can:  # started with the CAN server: its ports only once it is up
        deadline = time.monotonic() + AFTER_CAN_TIMEOUT_S
        while not can_server_up(seg) and time.monotonic() < deadline:
            time.sleep(0.02)
    try:
        server = server_factory(seg)
    except AaubotError as exc:
        rec = np.zeros(1, SERVER_DTYPE)[0]
        rec["pid"] = os.getpid()
        rec["state"] = int(ServerState.STOPPED)
        rec["message"] = str(exc).encode()[:159]
        seg.write("servers", rec, role)
        print(f"{what}: error: {exc}", file=sys.stderr, flush=True)
        return 2
    from aaubot.platform.servers.signals import on_stop_signals

    on_stop_signals(server.stop)
    server.status(ServerState.RUNNING)
    try:
        server.run()
    finally:
        server.close()
        server.message = "stopped"
        server.status(ServerState.STOPPED)
    return 0


def main_fts(argv: list[str] | None = None) -> int:
    """``python -m aaubot.platform.servers.serial_servers fts --shm NAME --fts PATH ...``"""
    p = argparse.ArgumentParser(prog="aaubot-fts-server")
    p.add_argument("--shm", required=True)
    p.add_argument("--fts", action="append", default=[], metavar="PATH",
                   help="serial device of one FTS amplifier (repeat; any order)")
    p.add_argument("--after-can", action="store_true", help=_AFTER_CAN_HELP)
    args = p.parse_args(argv)
    if not args.fts:
        print("fts-server: error: no FTS device path (--fts PATH)", file=sys.stderr)
        return 2
    from aaubot.platform.calibration import ThreeBeamSensor
    from aaubot.platform.serial import fts_layout, lorenz_driver  # noqa: F401 - imported
    # (and the calibration computed) before `--after-can` waits: 0.8 s of the start-up

    calibration = ThreeBeamSensor().calibration()
    return _serve(lambda seg: FtsServer(seg, args.fts, calibration=calibration,
                                        **serial_timers(seg)), ServerRole.RS485,
                  "fts-server", args)


def main_imu(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="aaubot-imu-server")
    p.add_argument("--shm", required=True)
    p.add_argument("--imu", required=True, metavar="PATH", help="serial device of the MTi")
    p.add_argument("--after-can", action="store_true", help=_AFTER_CAN_HELP)
    args = p.parse_args(argv)
    from aaubot.platform.serial import xsens_driver  # noqa: F401 - before the wait

    return _serve(lambda seg: ImuServer(seg, args.imu, **serial_timers(seg)), ServerRole.IMU,
                  "imu-server", args)


if __name__ == "__main__":
    which = sys.argv[1] if len(sys.argv) > 1 else ""
    if which == "fts":
        sys.exit(main_fts(sys.argv[2:]))
    if which == "imu":
        sys.exit(main_imu(sys.argv[2:]))
    print("usage: python -m aaubot.platform.servers.serial_servers fts|imu ...", file=sys.stderr)
    sys.exit(2)

