"""The virtual robot's compiled hot path: a control period's 1 ms steps in one call.

:meth:`VirtualRobot.step <aaubot.sim.robot.VirtualRobot.step>` runs, per 1 ms step, the
regulator kernel (:func:`~aaubot.sim.epos_regulator.robot_substep`) and the split
``mj_step`` (checks, ``mj_forwardSkip`` without sensors, ``mj_checkAcc``, integration).
From Python these are five calls per step through the bindings (a period of 4 steps:
about 950 us of CPU from Python, 800 us as one kernel call, this machine at load 11).
:func:`robot_steps` makes the whole period one call: a numba kernel that calls MuJoCo's
C functions itself, through their addresses in the ``libmujoco`` that the ``mujoco``
package has loaded (an address is a run-time argument, so the kernel is cached on disk
like the regulator).  Same functions, same order, same arguments as the Python loop: the
trajectory is bit for bit the same (``tests/sim/test_mjkernel.py``).

:func:`sensor_models` is the deterministic part of ``VirtualRobot.read`` (encoders,
potentiometers, EPOS velocity and current, FTS and IMU noise) in one kernel, with the same
IEEE operations in the same order as the numpy expressions it replaces.

Not covered: the bindings wrap each call in their error interception (``setjmp``; a
``mju_error`` becomes ``mujoco.FatalError``); these direct calls are not wrapped, so a
MuJoCo *error* inside a period (a fatal condition such as an exhausted arena - MuJoCo
reports the recoverable ones as warnings, which the robot checks after the period) is
undefined behaviour here, not an exception.

:data:`AVAILABLE` is False when numba or the library cannot be loaded; the virtual robot
then runs the Python loop (same numbers, slower).
"""

from __future__ import annotations

import ctypes
import math
import os

import numpy as np

from aaubot.sim.epos_regulator import (
    COMPILED,
    CUR_SET,
    FF_A,
    FF_V,
    MODE,
    NEEDS_INIT,
    POS_SET,
    RT,
    TT,
    VEL_SET,
    robot_substep,
)

AVAILABLE = False
FUNCTIONS = None
"""(checkPos, checkVel, checkAcc, integrate by integrator id) when AVAILABLE."""

try:
    if not COMPILED:
        raise ImportError("numba is not installed")
    import mujoco
    from llvmlite import ir
    from numba import njit, types
    from numba.extending import intrinsic

    @intrinsic
    def _call_md(typingctx, fn, m, d):
        """``fn(m, d)``: a C function ``void (const mjModel*, mjData*)`` at address ``fn``
        (a run-time argument, so that the kernels using it cache on disk)."""
        def codegen(context, builder, signature, args):
            i64 = ir.IntType(64)
            f = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(), [i64, i64])
                                 .as_pointer())
            builder.call(f, [args[1], args[2]])
            return context.get_dummy_value()
        return types.void(types.intp, types.intp, types.intp), codegen

    @intrinsic
    def _call_mdii(typingctx, fn, m, d, a, b):
        """``fn(m, d, int a, int b)`` (``mj_forwardSkip``)."""
        def codegen(context, builder, signature, args):
            i64, i32 = ir.IntType(64), ir.IntType(32)
            f = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(), [i64, i64, i32, i32])
                                 .as_pointer())
            builder.call(f, [args[1], args[2], builder.trunc(args[3], i32),
                             builder.trunc(args[4], i32)])
            return context.get_dummy_value()
        return types.void(types.intp, types.intp, types.intp, types.intp, types.intp), codegen

    @intrinsic
    def _fma(typingctx, a, b, c):
        """``a * b + c`` with one rounding (what the BLAS kernels numpy calls here do for
        its small matrix-vector products and dot products)."""
        def codegen(context, builder, signature, args):
            return builder.fma(*args)
        return types.float64(types.float64, types.float64, types.float64), codegen

    def _load():
        path = os.path.join(os.path.dirname(mujoco.__file__), f"libmujoco.so.{mujoco.__version__}")
        lib = ctypes.CDLL(path)  # the library the bindings already use (same handle)

        def addr(name: str) -> int:
            return int(ctypes.cast(getattr(lib, name), ctypes.c_void_p).value)

        integ = {int(mujoco.mjtIntegrator.mjINT_EULER): addr("mj_Euler"),
                 int(mujoco.mjtIntegrator.mjINT_IMPLICIT): addr("mj_implicit"),
                 int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST): addr("mj_implicit")}
        return (addr("mj_checkPos"), addr("mj_checkVel"), addr("mj_checkAcc"),
                addr("mj_forwardSkip"), integ)

    FUNCTIONS = _load()
    AVAILABLE = True
except (ImportError, OSError, AttributeError):  # pragma: no cover - no numba / no library
    def njit(*_a, **_k):
        return lambda fn: fn


if AVAILABLE:
    @njit(cache=True, nogil=True)
    def _robot_steps(check_pos, check_vel, check_acc, forward_skip, integrate, m, d, n,
                     stage0, x, dt, qpos, qvel, qadr, vadr, gear, qref, ktg, joint, tau,
                     actuator, ctrl):
        stage = stage0
        for _ in range(n):
            robot_substep(x, dt, qpos, qvel, qadr, vadr, gear, qref, ktg, joint, tau,
                          actuator, ctrl)
            _call_md(check_pos, m, d)
            _call_md(check_vel, m, d)
            _call_mdii(forward_skip, m, d, stage, 1)  # skip the sensors
            _call_md(check_acc, m, d)
            _call_md(integrate, m, d)
            stage = 0  # mjSTAGE_NONE
else:  # pragma: no cover
    _robot_steps = None


def robot_steps(model, data, n: int, stage0: int, x, dt, args: tuple) -> None:
    """``n`` 1 ms steps of the virtual robot (regulator kernel + split ``mj_step``); the
    first step's forward skips up to ``stage0`` (an ``mjtStage``), the others nothing.
    ``args``: :func:`robot_substep`'s arrays after ``dt``."""
    check_pos, check_vel, check_acc, fwd, integ = FUNCTIONS
    _robot_steps(check_pos, check_vel, check_acc, fwd, integ[int(model.opt.integrator)],
                 model._address, data._address, int(n), int(stage0), x, dt, *args)


TWO_PI = 2.0 * math.pi


@njit(cache=True, nogil=True)
def sensor_models(out, z, qpos, qvel, qadr, vadr, gear, gear_or_1, qref, actuated, lower,
                  upper, current, sensordata, fts_adr, imu_adr, sig, qc_rad, rad_s_per_rpm,
                  counts_per_turn, pot_max):
    """The sensor models of ``VirtualRobot.read`` (see there and :mod:`aaubot.sim.sensors`)
    for ``n`` joints and ``m`` motors, into ``out`` (3 n + m + 12 + 3 + 3 + 3: encoder
    angle, EPOS velocity, potentiometer angle, current, FTS right F M, left F M, IMU
    orientation noise rotation vector, gyro, accelerometer).  ``z``: the period's standard
    normal draws in read's order; ``sig``: the 8 noise sigmas (motor velocity,
    potentiometer, current, FTS force, FTS torque, gyro, accelerometer, orientation);
    ``fts_adr``: sensordata address of right force, right torque, left force, left torque;
    ``imu_adr``: of gyro and accelerometer.  Each line is the numpy expression it replaces,
    element by element (same operations, same order)."""
    n = qadr.shape[0]
    m = current.shape[0]
    nan = np.nan
    for j in range(n):
        q = qpos[qadr[j]]
        v = qvel[vadr[j]]
        if actuated[j]:
            counts = math.floor(gear[j] * (q - qref[j]) * counts_per_turn / TWO_PI + 0.5)
            out[j] = qref[j] + qc_rad * counts / gear_or_1[j]
            w_m = gear[j] * v + sig[0] * z[j]
            out[n + j] = np.round(w_m / rad_s_per_rpm) * rad_s_per_rpm / gear_or_1[j]
            c = (q - lower[j]) / (upper[j] - lower[j]) * pot_max + sig[1] * z[n + j]
            c = min(max(math.floor(c + 0.5), 0.0), pot_max)
            out[2 * n + j] = lower[j] + c / pot_max * (upper[j] - lower[j])
        else:
            out[j] = nan
            out[n + j] = nan
            out[2 * n + j] = nan
    b = 3 * n
    zb = 2 * n
    for k in range(m):
        out[b + k] = np.round((current[k] + sig[2] * z[zb + k]) * 1000.0) / 1000.0
    b += m
    zb += m
    for s in range(4):  # right force, right torque, left force, left torque
        sg = sig[3] if s % 2 == 0 else sig[4]
        a = fts_adr[s]
        for i in range(3):
            out[b + 3 * s + i] = -sensordata[a + i] + sg * z[zb + 3 * s + i]
    b += 12
    zb += 12
    for i in range(3):
        out[b + i] = sig[7] * z[zb + i]  # orientation noise rotation vector
        out[b + 3 + i] = sensordata[imu_adr[0] + i] + sig[5] * z[zb + 3 + i]
        out[b + 6 + i] = sensordata[imu_adr[1] + i] + sig[6] * z[zb + 6 + i]


@njit(cache=True, nogil=True)
def floor_contacts(efc_force, efc_address, dim, geom, frame, n, floor, geom_side, side,
                   force):
    """The floor contacts of the feet, for an elliptic friction cone: ``side[c]`` 1 (right
    foot), 2 (left) or 0 (not a foot-floor contact), ``force[c]`` the floor's force on the
    foot in world axes.  Per contact what ``mj_contactForce`` (a copy of ``efc_force`` for
    an elliptic cone) and ``frame.T @ f`` (numpy: a BLAS product, one fused multiply-add
    per term in order) give, negated when the foot is geom1."""
    for c in range(n):
        g0, g1 = geom[c, 0], geom[c, 1]
        s0, s1 = geom_side[g0], geom_side[g1]
        side[c] = 0
        if not (g0 == floor or g1 == floor):
            continue
        if s0 != 0:
            side[c] = s0
        elif s1 != 0:
            side[c] = s1
        else:
            continue
        a = efc_address[c]
        f0 = f1 = f2 = 0.0
        if a >= 0:
            f0 = efc_force[a]
            if dim[c] > 1:
                f1, f2 = efc_force[a + 1], efc_force[a + 2]
        for i in range(3):
            w = _fma(frame[c, 6 + i], f2, _fma(frame[c, 3 + i], f1, frame[c, i] * f0))
            force[c, i] = -w if s0 != 0 else w


@njit(cache=True, nogil=True)
def feet_truth(side, pos, force, p_toe, axis, min_fz, out):
    """Per foot ``s`` (1 right, 2 left; rows 0, 1 of ``p_toe``, ``axis`` and ``out``): the
    floor's normal force (sum of ``force[:, 2]`` in contact order), the number of
    contacts pushing more than ``min_fz`` and the least and greatest ``axis . (pos -
    p_toe)`` over them (``out[s - 1]`` = fz, count, min, max); ``out[2]``: the sum of all
    normal forces, right foot's contacts first, and ``out[3, :3]`` the sum of ``pos *
    fz`` (the ZMP's numerator).  The same sums in the same order as
    :class:`aaubot.walk.truth.TruthObserver` and ``VirtualRobot._cop`` wrote in numpy (a
    strided BLAS dot: one fused multiply-add per term)."""
    out[:] = 0.0
    out[0, 2] = out[1, 2] = np.inf
    out[0, 3] = out[1, 3] = -np.inf
    for s in (1, 2):
        r = s - 1
        for c in range(side.shape[0]):
            if side[c] != s:
                continue
            fz = force[c, 2]
            out[r, 0] += fz
            out[2, 0] += fz
            for i in range(3):
                out[3, i] += pos[c, i] * fz
            if fz > min_fz:
                x = axis[r, 0] * (pos[c, 0] - p_toe[r, 0])
                x = _fma(axis[r, 1], pos[c, 1] - p_toe[r, 1], x)
                x = _fma(axis[r, 2], pos[c, 2] - p_toe[r, 2], x)
                out[r, 1] += 1.0
                out[r, 2] = min(out[r, 2], x)
                out[r, 3] = max(out[r, 3], x)


@njit(cache=True, nogil=True)
def write_setpoints(x, modes, position, velocity, current, gear, joint, qref,
                    counts_per_turn):
    """``VirtualRobot.write`` for the EPOS position servo: the modes (a changed one
    restarts), then the position targets ``rint(G (q - q_ref) 8192 / 2 pi)`` qc of the
    position modes, the motor speeds ``G v`` of the velocity modes, the currents of the
    current mode - each group only once all its values are finite, in this order (what
    ``EposRegulator.set_modes`` / ``set_position_qc`` / ``set_velocity`` / ``set_current``
    do with masks).  Returns 0, ``1 + k`` for a non-finite position target of motor
    ``k``, -1 for a velocity, -2 for a current."""
    n = modes.shape[0]
    for k in range(n):
        new = float(modes[k])
        if new != x[MODE, k]:
            x[NEEDS_INIT, k] = 1.0
            x[MODE, k] = new
    for k in range(n):
        m = modes[k]
        if m == -1 or m == 1:  # POSITION, PROFILE_POSITION
            qc = gear[k] * (position[k] - qref[joint[k]]) * counts_per_turn / TWO_PI
            if not math.isfinite(qc):
                return 1 + k
    for k in range(n):
        m = modes[k]
        if m == -1 or m == 1:
            v = np.rint(gear[k] * (position[k] - qref[joint[k]]) * counts_per_turn / TWO_PI)
            x[POS_SET, k] = v
            x[TT, k] = v
            x[FF_V, k] = 0.0
            x[FF_A, k] = 0.0
    for k in range(n):
        m = modes[k]
        if (m == -2 or m == 3) and not math.isfinite(gear[k] * velocity[k]):
            return -1
    for k in range(n):
        m = modes[k]
        if m == -2 or m == 3:  # VELOCITY, PROFILE_VELOCITY
            w = gear[k] * velocity[k]
            x[VEL_SET, k] = w
            x[RT, k] = w
    for k in range(n):
        if modes[k] == -3 and not math.isfinite(current[k]):
            return -2
    for k in range(n):
        if modes[k] == -3:  # CURRENT
            x[CUR_SET, k] = current[k]
    return 0


__all__ = ["AVAILABLE", "feet_truth", "floor_contacts", "robot_steps", "sensor_models",
           "write_setpoints"]
