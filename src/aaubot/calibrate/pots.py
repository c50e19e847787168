"""``aaubot calibrate pots``: each joint's potentiometer zero and gain against the encoder.

The guided procedure (docs/platform.md, "First time on the robot"):

1. put the robot in a known pose (a jig, or hanging with the joints at their stops) and
   start the platform on it (``aaubot platform up ...``; its homing from the uncalibrated
   potentiometers only has to be plausible);
2. ``aaubot calibrate pots --attach NAME --known-deg A,B,...`` (the pose, 19 angles, seed
   order and signs) sweeps every actuated joint slowly from that pose in position mode and
   back, theta_cmd(t) = theta_start + s_j A (1 - cos(2 pi t / T)) / 2 with the pattern
   s_j of :data:`SWEEP_PATTERN` (a squat and a sway that keep both feet flat: the robot may
   stand; the knees move 2 A) (``--sweep-deg`` A,
   ``--sweep-s`` T of platform time; zero speed at both ends, peak speed pi A / T: keep it
   well inside the following-error window 0x6065), and records each cycle the encoder and
   the potentiometer (the raw
   analog input, 0x207C.1) of the joint's first amplifier;
3. the encoder is relative but exact through the gear: the joint angle of each sample is
   theta = known + (encoder - encoder at the start); least squares per joint of

       code = zero_code + theta_deg / deg_per_step      (seed eq. 3.2 inverted)

   gives both numbers (``numpy.linalg.lstsq``; residual RMS in steps reported);
4. the configuration file gets the new ``[[potentiometer]]`` values (``--out``, default
   the ``--robot-config`` file itself).

The sweep's own limits: a joint that would leave Table 5.3 is refused before anything
moves, naming it.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from aaubot.errors import ConfigError

__all__ = ["SWEEP_PATTERN", "fit_potentiometer", "run_pot_calibration"]

SWEEP_PATTERN = {
    # both feet stay flat on the floor (a closed chain: independent leg sweeps would fight
    # the ground and trip the following error): the pitch joints of each leg as a squat,
    # ankle : knee : hip = 1 : -2 : 1 (their sum, the foot-to-pelvis pitch, unchanged;
    # the left leg's pitch signs mirrored, Table 5.3), the roll joints as a sideways
    # parallelogram (ankle +1, hip -1 on both legs), the hip yaws together (the pelvis
    # turns over both feet); waist and arms free
    2: 1.0, 5: -1.0, 10: -1.0, 13: 1.0,  # roll: right ankle, right hip, left hip, left ankle
    3: 1.0, 4: -2.0, 6: 1.0,  # right ankle, knee, hip pitch
    12: -1.0, 11: 2.0, 9: -1.0,  # left ankle, knee, hip pitch
    7: 1.0, 8: 1.0,  # hip yaws
    15: 1.0, 16: 1.0, 17: 1.0, 18: 1.0, 19: 1.0,  # waist yaw, roll, pitch; arms
}
"""Direction and relative amplitude of each joint's sweep (seed joint number)."""


def fit_potentiometer(theta_deg, code) -> tuple[float, float, float, float, float]:
    """Least squares code = z + theta / d: returns (zero_code z, deg_per_step d, residual
    RMS in steps, standard error of z in steps, standard error of d in deg per step; the
    errors from the residual and the design, first-order in d = 1 / slope)."""
    import numpy as np

    theta_deg = np.asarray(theta_deg, dtype=float)
    code = np.asarray(code, dtype=float)
    a = np.column_stack([np.ones_like(theta_deg), theta_deg])
    (z, k), *_ = np.linalg.lstsq(a, code, rcond=None)
    if not abs(k) > 1e-9:
        raise ConfigError("the sweep did not move the joint: no gain to fit")
    resid = code - a @ np.array([z, k])
    dof = max(1, len(code) - 2)
    cov = np.linalg.inv(a.T @ a) * float(resid @ resid) / dof
    se_z, se_k = float(np.sqrt(cov[0, 0])), float(np.sqrt(cov[1, 1]))
    return (float(z), float(1.0 / k), float(np.sqrt(np.mean(resid ** 2))), se_z,
            se_k / float(k) ** 2)


def run_pot_calibration(name: str, known_deg, config, sweep_deg: float = 3.0,
                        sweep_s: float = 2.0, progress=None) -> dict:
    """Sweep on the attached platform ``name``; returns the fit per joint and the new
    config (``"config"``: a :class:`~aaubot.platform.config.RobotConfig`)."""
    import numpy as np

    from aaubot.platform.config import ADC_MV_PER_STEP, PotCalibration
    from aaubot.platform.robotio import FIRST_MOTOR_OF_JOINT, attach_platform
    from aaubot.robot.description import default_description
    from aaubot.robot.joints import ACTUATED
    from aaubot.robot.wiring import MOTORS_BY_INDEX, N_MOTORS
    from aaubot.robotio.interface import CommandSet

    known = np.radians(np.asarray(known_deg, dtype=float))
    desc = default_description()
    amp = math.radians(sweep_deg)
    pattern = np.zeros(19)
    for jn, sj in SWEEP_PATTERN.items():
        pattern[jn - 1] = sj
    for j in ACTUATED:
        spec = desc.joint(j)
        end = known[j.index] + pattern[j.index] * amp
        if not (spec.lower_rad <= min(known[j.index], end)
                and max(known[j.index], end) <= spec.upper_rad):
            raise ConfigError(f"joint {int(j)} ({j.joint_name}): a sweep of "
                              f"{pattern[j.index] * sweep_deg:+g} "
                              f"deg from {known_deg[j.index]:g} deg leaves Table 5.3 "
                              f"[{math.degrees(spec.lower_rad):.1f}, "
                              f"{math.degrees(spec.upper_rad):.1f}] deg")
    io = attach_platform(name, require_homed=True)
    t0 = time.monotonic()
    try:
        period = io.control_period_s
        n = max(20, int(round(sweep_s / period)))
        snap = io.read()
        start = snap.joint_position_rad.copy()
        first = np.array([FIRST_MOTOR_OF_JOINT[j.index] for j in ACTUATED])
        theta = np.zeros((n, len(ACTUATED)))
        codes = np.zeros((n, len(ACTUATED)))
        joint_of_motor = np.array([m.joint.index for m in MOTORS_BY_INDEX])
        mode = np.full(N_MOTORS, int(io.position_mode))
        zeros = np.zeros(N_MOTORS)
        idx = np.array([j.index for j in ACTUATED])
        for k in range(n):
            snap = io.read()
            epos = io.segment.read("epos")
            theta[k] = np.degrees(known[idx] + snap.joint_position_rad[idx] - start[idx])
            codes[k] = epos["motor"]["pot_mv"][first] / ADC_MV_PER_STEP
            target = start + pattern * amp * 0.5 * (1.0 - math.cos(2.0 * math.pi * (k + 1)
                                                                   / n))
            io.write(CommandSet(mode, target[joint_of_motor], zeros, zeros))
            io.step()
            if progress is not None and k % max(1, n // 10) == 0:
                progress(k, n)
        io.write(CommandSet(mode, start[joint_of_motor], zeros, zeros))
        io.step()
    finally:
        io.close()
    joints = {}
    pots = {}
    for i, j in enumerate(ACTUATED):
        z, d, rms, se_z, se_d = fit_potentiometer(theta[:, i], codes[:, i])
        old = config.pot(j)
        pots[j] = PotCalibration(j, round(z, 4), round(d, 8))
        joints[str(int(j))] = {"name": j.joint_name, "zero_code": round(z, 4),
                               "deg_per_step": round(d, 8), "residual_rms_steps": round(rms, 3),
                               "zero_code_se": round(se_z, 4), "deg_per_step_se": round(se_d, 8),
                               "previous_zero_code": old.zero_code,
                               "previous_deg_per_step": old.deg_per_step,
                               "swept_deg": round(float(np.ptp(theta[:, i])), 3)}
    return {"joints": joints, "samples": n, "duration_s": round(time.monotonic() - t0, 2),
            "config": config.with_potentiometers(pots)}


def register_pots(groups) -> None:
    from aaubot.cli_types import float_in, positive_float

    p = groups["calibrate"].add_parser(
        "pots", help="potentiometer zero and gain of every joint against the encoder (slow "
                     "sweep on a running platform); writes the robot configuration",
        description=__doc__.split("\n\n")[1])
    p.add_argument("--attach", required=True, metavar="SHM_NAME",
                   help="the running platform (`platform up` prints its shared memory "
                        "/dev/shm/aaubot-NAME)")
    p.add_argument("--known-deg", required=True, metavar="A,B,...",
                   help="the pose the robot is held in at the start: 19 joint angles, deg "
                        "(seed order and signs; the toes are ignored)")
    p.add_argument("--sweep-deg", type=float_in(0.2, 20.0), default=3.0, metavar="DEG",
                   help="sweep amplitude from the known pose, deg (default 3)")
    p.add_argument("--sweep-s", type=positive_float, default=2.0, metavar="S",
                   help="sweep duration, s of platform time (out and back; default 2: peak "
                        "speed 4.7 deg/s at 3 deg)")
    p.add_argument("--robot-config", type=Path, default=None, metavar="TOML",
                   help="the configuration to start from (default: the checked-in robot.toml)")
    p.add_argument("--out", type=Path, default=None, metavar="TOML",
                   help="write the calibrated configuration here (default: --robot-config, "
                        "or the checked-in robot.toml)")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(func=_cmd_pots)


def _cmd_pots(args) -> int:
    import json
    import sys

    import numpy as np

    from aaubot.platform.config import DEFAULT_CONFIG_PATH, load_config

    try:
        known = [float(v) for v in args.known_deg.split(",")]
    except ValueError:
        raise ConfigError("--known-deg: 19 comma-separated angles (deg)") from None
    if len(known) != 19 or not all(math.isfinite(v) for v in known):
        raise ConfigError(f"--known-deg: 19 finite angles (deg), got {len(known)}")
    config = load_config(args.robot_config)
    out = args.out or args.robot_config or DEFAULT_CONFIG_PATH

    def progress(k: int, n: int) -> None:
        if not args.json:
            print(f"sweep {100 * k // n:3d} %", file=sys.stderr, flush=True)

    if not args.json:
        print("calibrate pots: the robot must be in the known pose now; sweeping every joint "
              f"+{args.sweep_deg:g} deg and back over {args.sweep_s:g} s", flush=True)
    result = run_pot_calibration(args.attach, np.array(known), config, args.sweep_deg,
                                 args.sweep_s, progress)
    Path(out).write_text(result.pop("config").to_toml(), encoding="utf-8")
    result["written"] = str(out)
    if args.json:
        print(json.dumps(result))
    else:
        for jn, r in result["joints"].items():
            print(f"joint {int(jn):2d} {r['name']:22s} zero {r['zero_code']:8.2f} "
                  f"(was {r['previous_zero_code']:.2f})  deg/step {r['deg_per_step']:.5f} "
                  f"(was {r['previous_deg_per_step']:.5f})  residual "
                  f"{r['residual_rms_steps']:.2f} steps")
        print(f"written: {out}")
    return 0
