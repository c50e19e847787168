"""MCAP log of a walk that Foxglove opens: JSON messages, one JSON Schema per channel.

Channels (``log_time`` = simulated time in ns; SI units, joint vectors in seed order 1..19,
motor vectors in Table K.1 order):

=================  ===============================================================
``/joint_states``  true angle, measured (encoder) angle, commanded and gait reference
                   (rad), per joint name
``/commands``      amplifier mode, position set-point (rad), current set-point (A) and
                   measured current (A) per motor
``/fts``           force (N) and moment (N m) of the right and left ankle sensors
``/imu``           orientation (w, x, y, z), rate of turn (rad/s), specific force (m/s^2)
``/zmp``           ZMP reference, estimate (FTS) and truth (m), x and y
``/phase``         support phase of the plan, the observer and the truth (seed names)
=================  ===============================================================
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from aaubot.dynamics.phases import SupportPhase
from aaubot.robot.joints import JOINT_NAMES
from aaubot.robot.wiring import MOTORS_BY_INDEX

MOTOR_NAMES = tuple(s.name for s in MOTORS_BY_INDEX)


def _num_array(n: int, desc: str) -> dict:
    return {"type": "array", "items": {"type": ["number", "null"]}, "minItems": n,
            "maxItems": n, "description": desc}


def _xy(desc: str) -> dict:
    return {"type": "object", "description": desc,
            "properties": {"x": {"type": ["number", "null"]}, "y": {"type": ["number", "null"]}}}


SCHEMAS: dict[str, dict] = {
    "/joint_states": {"title": "aaubot.JointStates", "type": "object", "properties": {
        "names": {"type": "array", "items": {"type": "string"}},
        "true_rad": _num_array(19, "simulator joint angles"),
        "measured_rad": _num_array(19, "encoder joint angles (toes: null)"),
        "command_rad": _num_array(19, "commanded reference (gait + ZMP controller)"),
        "reference_rad": _num_array(19, "gait trajectory")}},
    "/commands": {"title": "aaubot.Commands", "type": "object", "properties": {
        "names": {"type": "array", "items": {"type": "string"}},
        "mode": {"type": "array", "items": {"type": "integer"},
                 "description": "EPOS mode of operation (0x6060; 0 = disabled)"},
        "position_rad": _num_array(23, "joint-side position set-point"),
        "current_a": _num_array(23, "current set-point"),
        "measured_current_a": _num_array(23, "measured motor current")}},
    "/fts": {"title": "aaubot.ForceTorque", "type": "object", "properties": {
        side: {"type": "object", "properties": {
            "force_n": _num_array(3, "sensor frame"), "moment_nm": _num_array(3, "sensor frame")}}
        for side in ("right", "left")}},
    "/imu": {"title": "aaubot.Imu", "type": "object", "properties": {
        "orientation_wxyz": _num_array(4, "IMU frame in the world"),
        "rate_of_turn_rad_s": _num_array(3, "IMU frame"),
        "acceleration_m_s2": _num_array(3, "specific force, IMU frame")}},
    "/zmp": {"title": "aaubot.Zmp", "type": "object", "properties": {
        "reference": _xy("plan (robot frame, m)"), "estimate": _xy("FTS estimate (m)"),
        "truth": _xy("CoP of the floor contacts (m)")}},
    "/phase": {"title": "aaubot.Phase", "type": "object", "properties": {
        "plan": {"type": "string"}, "observer": {"type": "string"},
        "truth": {"type": "string"}}},
}


def _clean(a) -> list:
    return [None if not np.isfinite(v) else float(v) for v in np.asarray(a, dtype=float)]


def _phase(v: int) -> str:
    try:
        return SupportPhase(int(v)).seed_name
    except ValueError:
        return ""


def write_walk_mcap(path: Path, log, rate_hz: float = 50.0) -> dict:
    """Write the log decimated to ``rate_hz``; returns counts per channel."""
    from mcap.writer import Writer

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    period = float(np.median(np.diff(log.time_s))) if log.n > 1 else 0.004
    every = max(1, int(round(1.0 / (rate_hz * period))))
    counts = {t: 0 for t in SCHEMAS}
    with path.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="aaubot")
        ch = {}
        for topic, schema in SCHEMAS.items():
            sid = w.register_schema(schema["title"], "jsonschema",
                                    json.dumps(schema).encode())
            ch[topic] = w.register_channel(topic, "json", sid)
        for i in range(0, log.n, every):
            t_ns = int(round(log.time_s[i] * 1e9))
            msgs = {
                "/joint_states": {"names": list(JOINT_NAMES), "true_rad": _clean(log.q_true[i]),
                                  "measured_rad": _clean(log.q_meas[i]),
                                  "command_rad": _clean(log.q_cmd[i]),
                                  "reference_rad": _clean(log.q_ref[i])},
                "/commands": {"names": list(MOTOR_NAMES),
                              "mode": [int(v) for v in log.cmd_mode[i]],
                              "position_rad": _clean(log.cmd_position[i]),
                              "current_a": _clean(log.cmd_current[i]),
                              "measured_current_a": _clean(log.current_a[i])},
                "/fts": {"right": {"force_n": _clean(log.fts[i, :3]),
                                   "moment_nm": _clean(log.fts[i, 3:6])},
                         "left": {"force_n": _clean(log.fts[i, 6:9]),
                                  "moment_nm": _clean(log.fts[i, 9:])}},
                "/imu": {"orientation_wxyz": _clean(log.imu[i, :4]),
                         "rate_of_turn_rad_s": _clean(log.imu[i, 4:7]),
                         "acceleration_m_s2": _clean(log.imu[i, 7:])},
                "/zmp": {k: dict(zip("xy", _clean(v), strict=True)) for k, v in
                         (("reference", log.zmp_ref[i]), ("estimate", log.zmp_est[i]),
                          ("truth", log.zmp_true[i]))},
                "/phase": {"plan": _phase(log.phase_plan[i]),
                           "observer": _phase(log.phase_obs[i]),
                           "truth": _phase(log.phase_true[i])},
            }
            for topic, msg in msgs.items():
                w.add_message(ch[topic], log_time=t_ns, publish_time=t_ns,
                              data=json.dumps(msg, allow_nan=False).encode(),
                              sequence=counts[topic])
                counts[topic] += 1
        w.finish()
    return counts


__all__ = ["SCHEMAS", "write_walk_mcap"]
