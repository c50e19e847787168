"""Python client of the lockstep simulator (seed Table 4.2 calls), wire format v1.

>>> sim = SimClient(port=7450)                       # doctest: +SKIP
>>> sim.set_theta_pos(np.zeros(19)); sim.step_forward()  # doctest: +SKIP
>>> sim.get_zmp()                                    # doctest: +SKIP

Joint vectors are seed order 1..19 (rad, rad/s, rad/s^2, N m); point sets are (n, 3)
arrays in the world frame (m, m/s, m/s^2).  Error replies raise :class:`RemoteError`.
"""

from __future__ import annotations

import itertools
import socket
from typing import Any

import numpy as np

from aaubot.errors import ProtocolError
from aaubot.sim.protocol import (
    DEFAULT_HOST,
    DEFAULT_PORT,
    PROTOCOL_VERSION,
    RemoteError,
    decode_json,
    encode_frame,
    recv_frame_bytes,
)


def _arr(x: Any) -> np.ndarray | None:
    """A reply vector/matrix as an array (JSON null entries become NaN); None stays None."""
    if x is None:
        return None

    def clean(v: Any) -> Any:
        return [clean(y) for y in v] if isinstance(v, list) else (np.nan if v is None else v)

    return np.array(clean(x), dtype=float)


class SimClient:
    """A connection to ``aaubot sim serve``."""

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 timeout_s: float = 60.0):
        self.sock = socket.create_connection((host, port), timeout=timeout_s)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._ids = itertools.count(1)
        self.info = self.call("hello")

    # --- transport --------------------------------------------------------------------
    def call(self, name: str, **args: Any) -> dict:
        """Send one request and wait for its reply; returns the ``result`` object."""
        rid = next(self._ids)
        args = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in args.items()
                if v is not None}
        self.sock.sendall(encode_frame({"v": PROTOCOL_VERSION, "id": rid, "call": name,
                                        "args": args}))
        frame = recv_frame_bytes(self.sock)
        if frame is None or frame[1] is None:
            raise ProtocolError(f"simulator closed the connection during {name!r}")
        reply = decode_json(frame[1])
        if reply.get("id") != rid:
            raise ProtocolError(f"reply id {reply.get('id')!r} does not match request {rid}")
        if not reply.get("ok"):
            err = reply.get("error", {})
            raise RemoteError(err.get("code", "?"), err.get("message", ""))
        return reply["result"]

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> SimClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- seed Table 4.2 ----------------------------------------------------------------
    def get_theta_pos(self) -> np.ndarray:
        """Joint angles (19, rad), ground truth."""
        return _arr(self.call("get_theta_pos")["theta_rad"])

    def get_theta_vel(self) -> np.ndarray:
        return _arr(self.call("get_theta_vel")["theta_vel_rad_s"])

    def get_theta_acc(self) -> np.ndarray:
        return _arr(self.call("get_theta_acc")["theta_acc_rad_s2"])

    def get_Pj_pos(self) -> np.ndarray:  # noqa: N802 - the seed's name
        """(19, 3) joint axis points."""
        return _arr(self.call("get_Pj_pos")["position_m"])

    def get_Pj_vel(self) -> np.ndarray:  # noqa: N802
        return _arr(self.call("get_Pj_vel")["velocity_m_s"])

    def get_Pj_acc(self) -> np.ndarray:  # noqa: N802
        return _arr(self.call("get_Pj_acc")["acceleration_m_s2"])

    def get_P_pos(self) -> np.ndarray:  # noqa: N802
        """(n_links, 3) link CoMs, order of ``info['links']``."""
        return _arr(self.call("get_P_pos")["position_m"])

    def get_P_vel(self) -> np.ndarray:  # noqa: N802
        return _arr(self.call("get_P_vel")["velocity_m_s"])

    def get_P_acc(self) -> np.ndarray:  # noqa: N802
        return _arr(self.call("get_P_acc")["acceleration_m_s2"])

    def get_zmp(self) -> np.ndarray | None:
        """ZMP (3,) = CoP of the floor contacts; None without contact."""
        return _arr(self.call("get_zmp")["zmp_m"])

    def get_torq(self) -> np.ndarray:
        """Applied joint torques (19, N m)."""
        return _arr(self.call("get_torq")["torque_nm"])

    def set_theta_pos(self, theta_rad: np.ndarray, joints: list[str] | None = None) -> list[str]:
        """Profile-position targets (19, rad); returns the joints clamped to Table 5.3."""
        return self.call("set_theta_pos", theta_rad=np.asarray(theta_rad, dtype=float),
                         joints=joints)["clamped"]

    def set_theta_vel(self, max_velocity_rad_s: np.ndarray) -> np.ndarray:
        """Profile velocity per joint (19, rad/s), capped at Table 5.2."""
        return _arr(self.call("set_theta_vel", max_velocity_rad_s=np.asarray(
            max_velocity_rad_s, dtype=float))["max_velocity_rad_s"])

    def set_theta_acc(self, max_acceleration_rad_s2: np.ndarray) -> None:
        self.call("set_theta_acc",
                  max_acceleration_rad_s2=np.asarray(max_acceleration_rad_s2, dtype=float))

    def set_torq(self, torque_nm: np.ndarray, joints: list[str] | None = None) -> np.ndarray:
        """Joint torques (19, N m) in current mode; returns the 23 motor currents (A)."""
        return _arr(self.call("set_torq", torque_nm=np.asarray(torque_nm, dtype=float),
                              joints=joints)["current_a"])

    def set_current(self, current_a: np.ndarray) -> None:
        """Per-motor currents (23, A): load sharing on the dual-motor joints."""
        self.call("set_current", current_a=np.asarray(current_a, dtype=float))

    def revert(self, seed: int | None = None, q0_rad: np.ndarray | None = None) -> float:
        """Reset the world (seed's revert_webots)."""
        return self.call("revert", seed=seed, q0_rad=None if q0_rad is None else
                         np.asarray(q0_rad, dtype=float))["time_s"]

    def step_forward(self, n: int = 1) -> float:
        """Advance n control periods; returns the simulation time (s)."""
        return self.call("step_forward", n=int(n))["time_s"]

    # --- extras ------------------------------------------------------------------------
    def get_sensors(self) -> dict:
        """The noisy sensor snapshot (encoders, potentiometers, currents, FTS, IMU)."""
        return self.call("get_sensors")

    def get_ground_truth(self) -> dict:
        return self.call("get_ground_truth")


__all__ = ["RemoteError", "SimClient"]
