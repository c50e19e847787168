"""Headless offscreen rendering of the virtual robot to PNG and MP4.

MuJoCo renders through EGL (``MUJOCO_GL=egl``; Mesa's ``libEGL``/``libgl1-mesa-dri``, which
``scripts/bootstrap.sh`` installs); the GL context is created here directly, so rendering
works whichever backend ``mujoco`` was imported with.  Each frame overlays, as MuJoCo scene
user geoms:

* the support polygon: convex hull (``scipy.spatial.ConvexHull``) of the bottom corners of
  the contact boxes (sole and toe) of every foot that carries load, green lines on the floor;
* the ZMP: CoP of the floor contact forces (ground truth), a red disc;
* the CoM: a blue ball, with its ground projection (GCoM, seed 2.4) as a blue disc and a
  thin line between them;
* the time and the support phase, top left.

The camera follows the pelvis.  A walk's MP4 (:class:`VideoRecorder`) is rendered in a
second process from states recorded during the walk, so the control loop never waits for
the renderer.

Videos are written with ``imageio`` (ffmpeg, H.264).
"""

from __future__ import annotations

import csv
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aaubot.errors import ConfigError, DeviceError

SUPPORT_RGBA = (0.1, 0.9, 0.2, 1.0)
ZMP_RGBA = (0.95, 0.1, 0.1, 1.0)
COM_RGBA = (0.1, 0.3, 0.95, 1.0)
LOADED_FOOT_N = 5.0
"""A foot belongs to the support polygon when the floor pushes it with more than this."""
_FAST_X264 = ["-preset", "veryfast"]
"""H.264 encoder speed: 14 ms of ffmpeg CPU per 640x480 frame instead of 28 (same quality)."""


def _gl_context(width: int, height: int):
    backend = os.environ.get("MUJOCO_GL", "egl").lower() or "egl"
    try:
        if backend == "egl":
            from mujoco.egl import GLContext
        elif backend == "osmesa":
            from mujoco.osmesa import GLContext
        else:
            from mujoco.glfw import GLContext
        ctx = GLContext(width, height)
        ctx.make_current()
        return ctx
    except Exception as exc:  # noqa: BLE001 - any GL failure means: no rendering here
        raise DeviceError(f"cannot create an offscreen OpenGL context with MUJOCO_GL="
                          f"{backend} ({type(exc).__name__}: {exc}); install libegl1 "
                          "libegl-mesa0 libgl1-mesa-dri (scripts/bootstrap.sh)") from exc


class OffscreenRenderer:
    """Renders one MuJoCo model to RGB arrays with the overlays of this module."""

    def __init__(self, model, width: int = 640, height: int = 480):
        import mujoco

        if not (16 <= width <= 4096 and 16 <= height <= 4096):
            raise ConfigError(f"image size {width}x{height} px out of 16..4096")
        self.mujoco = mujoco
        self.model = model
        self.width, self.height = width, height
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        # Software rasteriser (Mesa llvmpipe, no GPU here): of the 0.6 s of CPU a 640x480
        # frame took, the 4x multisampling, the 4096 px shadow map and the floor's
        # reflection were 0.54 s.  Without them a frame costs about 60 ms and shows the
        # same robot, overlays and caption (docs/sim.md, "Video").
        model.vis.quality.offsamples = 0
        self._ctx = _gl_context(width, height)
        self.scene = mujoco.MjvScene(model, maxgeom=4000)
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
                     mujoco.mjtRndFlag.mjRND_SKYBOX):
            self.scene.flags[flag] = 0
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance = 2.6
        self.camera.azimuth = 135.0
        self.camera.elevation = -15.0
        self.option = mujoco.MjvOption()
        self.option.geomgroup[3] = 0  # the contact boxes have visual twins in group 1
        self.context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.context)
        self.viewport = mujoco.MjrRect(0, 0, width, height)
        self._rgb = np.empty((height, width, 3), dtype=np.uint8)

    def _add_geom(self, gtype, size, pos, rgba, mat=None) -> None:
        mj = self.mujoco
        if self.scene.ngeom >= self.scene.maxgeom:
            return
        g = self.scene.geoms[self.scene.ngeom]
        mj.mjv_initGeom(g, gtype, np.asarray(size, dtype=float), np.asarray(pos, dtype=float),
                        np.eye(3).ravel() if mat is None else mat, np.asarray(rgba, np.float32))
        self.scene.ngeom += 1

    def _add_line(self, a, b, width, rgba) -> None:
        mj = self.mujoco
        if self.scene.ngeom >= self.scene.maxgeom:
            return
        g = self.scene.geoms[self.scene.ngeom]
        mj.mjv_initGeom(g, mj.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3),
                        np.eye(3).ravel(), np.asarray(rgba, np.float32))
        mj.mjv_connector(g, mj.mjtGeom.mjGEOM_CAPSULE, width, np.asarray(a, dtype=float),
                         np.asarray(b, dtype=float))
        self.scene.ngeom += 1

    def render(self, data, overlay: Overlay | None = None,
               lookat: np.ndarray | None = None,
               text: tuple[str, str] | None = None) -> np.ndarray:
        """One RGB frame (height, width, 3) of ``data`` with the overlay drawn; ``text``:
        (labels, values) printed in the top-left corner (e.g. time and phase)."""
        mj = self.mujoco
        self._ctx.make_current()
        if lookat is not None:
            self.camera.lookat[:] = lookat
        mj.mjv_updateScene(self.model, data, self.option, None, self.camera,
                           mj.mjtCatBit.mjCAT_ALL, self.scene)
        if overlay is not None:
            z = 0.002  # just above the floor
            hull = overlay.support_polygon_xy
            if hull is not None and len(hull) >= 2:
                for k in range(len(hull)):
                    a, b = hull[k], hull[(k + 1) % len(hull)]
                    self._add_line((a[0], a[1], z), (b[0], b[1], z), 0.006, SUPPORT_RGBA)
            disc = mj.mjtGeom.mjGEOM_CYLINDER
            if overlay.zmp_m is not None:
                self._add_geom(disc, (0.035, 0.002, 0), (overlay.zmp_m[0], overlay.zmp_m[1],
                                                         z + 0.002), ZMP_RGBA)
            if overlay.com_m is not None:
                c = overlay.com_m
                self._add_geom(mj.mjtGeom.mjGEOM_SPHERE, (0.04, 0, 0), c, COM_RGBA)
                self._add_geom(disc, (0.015, 0.002, 0), (c[0], c[1], z + 0.003), COM_RGBA)
                self._add_line((c[0], c[1], z), c, 0.003, COM_RGBA)
        mj.mjr_render(self.viewport, self.scene, self.context)
        if text is not None:
            mj.mjr_overlay(mj.mjtFont.mjFONT_NORMAL, mj.mjtGridPos.mjGRID_TOPLEFT,
                           self.viewport, text[0], text[1], self.context)
        mj.mjr_readPixels(self._rgb, None, self.viewport, self.context)
        return np.flipud(self._rgb).copy()

    def close(self) -> None:
        self.context.free()
        self._ctx.free()


@dataclass(frozen=True)
class Overlay:
    """What to draw on top of the robot (world frame, m)."""

    support_polygon_xy: np.ndarray | None  # (k, 2) hull vertices, counter-clockwise
    zmp_m: np.ndarray | None
    com_m: np.ndarray | None


def support_polygon_xy(robot) -> np.ndarray | None:
    """Convex hull of the contact-box bottom corners of the loaded feet (ground truth)."""
    gt = robot.ground_truth()
    loaded = {"right": gt.contact_force_right_n[2] > LOADED_FOOT_N,
              "left": gt.contact_force_left_n[2] > LOADED_FOOT_N}
    return loaded_feet_hull_xy(robot.model, robot.data, robot.index.foot_geoms, loaded)


def loaded_feet_hull_xy(model, data, foot_geoms: dict, loaded: dict) -> np.ndarray | None:
    """Convex hull (k, 2) of the bottom corners of the contact boxes ``foot_geoms[side]``
    of the feet with ``loaded[side]``, at the geom poses in ``data``; None below 3 points."""
    from scipy.spatial import ConvexHull

    pts = []
    for side in ("right", "left"):
        if not loaded[side]:
            continue
        for g in foot_geoms[side]:
            half = model.geom_size[g]
            R = data.geom_xmat[g].reshape(3, 3)
            for sx in (-1, 1):
                for sy in (-1, 1):
                    pts.append((data.geom_xpos[g] + R @ (sx * half[0], sy * half[1],
                                                         -half[2]))[:2])
    if len(pts) < 3:
        return None
    pts = np.array(pts)
    hull = ConvexHull(pts)
    return pts[hull.vertices]


def overlay_of(robot) -> Overlay:
    gt = robot.ground_truth()
    return Overlay(support_polygon_xy(robot), gt.zmp_m, gt.com_m)


# --- video of recorded states, in a second process --------------------------------------------


def parse_video_size(text: str) -> tuple[int, int]:
    """``WxH`` in pixels (16..4096 each), e.g. ``1280x720``."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ConfigError(f"video size {text!r}: expected WxH in pixels, e.g. 1280x720") \
            from None
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise ConfigError(f"video size {text!r}: width and height must be 16..4096 px")
    return w, h


def frame_text(time_s: float, phase: str) -> tuple[str, str]:
    """The caption of a frame: simulated time (s) and support phase."""
    return "time\nphase", f"{time_s:6.2f} s\n{phase}"


def _pelvis_lookat(model, data) -> np.ndarray:
    """The camera target: the pelvis (the robot walks away from a fixed one)."""
    return data.xpos[model.body("pelvis").id].copy()


class VideoRecorder:
    """An MP4 rendered in a second process from states recorded during a run, so that the
    run never waits for the renderer: :meth:`add` queues one frame's state (time, phase,
    ``qpos``, the feet's floor forces, ZMP, CoM), :meth:`close` waits for the last frame
    and returns ``(frames written, why not or None)``.

    The camera tracks the pelvis; each frame carries the time and the phase; the overlay
    (support polygon of the loaded feet, ZMP, CoM) is drawn from the recorded state.
    ``model_xml`` is the simulated model's MJCF (compiled again in the renderer).

    The renderer is ``python -m aaubot.viz.render`` fed with pickles on its stdin (a
    thread here writes them, so a renderer that lags never blocks the run).  Not
    ``multiprocessing``: its spawned child imports the caller's ``__main__`` again, so a
    user's script without a ``__main__`` guard ran its whole walk a second time inside
    the renderer before the first frame (measured: 50 s instead of 8)."""

    def __init__(self, model_xml: str, path: Path, width: int, height: int, fps: float,
                 foot_geoms: dict):
        import queue
        import subprocess
        import sys
        import threading

        if not (16 <= width <= 4096 and 16 <= height <= 4096):
            raise ConfigError(f"image size {width}x{height} px out of 16..4096")
        self.path = Path(path)
        self._proc = subprocess.Popen([sys.executable, "-m", "aaubot.viz.render"],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._queue.put((model_xml, str(self.path), int(width), int(height), float(fps),
                         {k: tuple(v) for k, v in foot_geoms.items()}))
        self._feeder = threading.Thread(target=self._feed, name="aaubot-video-feed",
                                        daemon=True)
        self._feeder.start()
        self.queued = 0

    def _feed(self) -> None:
        import pickle

        stdin = self._proc.stdin
        try:
            while True:
                item = self._queue.get()
                pickle.dump(item, stdin, protocol=pickle.HIGHEST_PROTOCOL)
                stdin.flush()  # now, not when 8 KiB have gathered: the renderer starts early
                if item is None:
                    break
            stdin.close()
        except (OSError, ValueError):
            pass  # the renderer is gone: close() says why

    def add(self, time_s: float, phase: str, qpos: np.ndarray, fz_right_n: float,
            fz_left_n: float, zmp_m: np.ndarray | None, com_m: np.ndarray) -> None:
        self._queue.put((float(time_s), str(phase), np.array(qpos, dtype=float),
                         float(fz_right_n), float(fz_left_n),
                         None if zmp_m is None else np.array(zmp_m, dtype=float),
                         np.array(com_m, dtype=float)))
        self.queued += 1

    def close(self, timeout_s: float = 600.0) -> tuple[int, str | None]:
        import pickle
        import threading

        self._queue.put(None)
        timer = threading.Timer(timeout_s, self._proc.kill)
        timer.start()
        try:
            frames, error = pickle.load(self._proc.stdout)
        except (EOFError, OSError, pickle.UnpicklingError, ValueError, TypeError):
            frames, error = 0, (f"the renderer gave no answer within {timeout_s:g} s"
                                if not timer.is_alive() else
                                f"the renderer exited ({self._proc.poll()}) without an answer")
        finally:
            timer.cancel()
        self._feeder.join(5.0)
        try:
            self._proc.wait(5.0)
        except Exception:  # noqa: BLE001 - a renderer that hangs on exit is ended
            self._proc.kill()
        self._proc.stdout.close()
        return frames, error


def _render_worker(stdin, stdout) -> None:
    """The renderer process of :class:`VideoRecorder`: a header pickle (model XML, path,
    size, fps, foot geoms), then one pickle per frame, None at the end (or end of file:
    the run is gone); answers one pickle ``(frames, error)``.

    Mesa's llvmpipe rasterises in as many threads as the machine has cores; beside the
    control loop (one core of two here) they only contend: a 640x480 frame costs about 30
    ms of CPU in 2 threads and 20 ms in the calling thread (``LP_NUM_THREADS=0``), in the
    same wall time.  Set before the GL context exists; an explicit setting is kept."""
    import pickle

    os.environ.setdefault("LP_NUM_THREADS", "0")
    frames = 0
    error = None
    renderer = writer = None
    try:
        import imageio.v2 as imageio
        import mujoco

        model_xml, path, width, height, fps, foot_geoms = pickle.load(stdin)
        model = mujoco.MjModel.from_xml_string(model_xml)
        data = mujoco.MjData(model)
        renderer = OffscreenRenderer(model, width, height)
        writer = imageio.get_writer(path, fps=fps, codec="libx264", quality=7,
                                    macro_block_size=8, ffmpeg_params=_FAST_X264)
        while True:
            try:
                item = pickle.load(stdin)
            except EOFError:
                break  # the run ended without saying so: write what came
            if item is None:
                break
            t, phase, qpos, fz_r, fz_l, zmp, com = item
            data.qpos[:] = qpos
            mujoco.mj_fwdPosition(model, data)
            hull = loaded_feet_hull_xy(model, data, foot_geoms,
                                       {"right": fz_r > LOADED_FOOT_N,
                                        "left": fz_l > LOADED_FOOT_N})
            z = None if zmp is None else np.array([zmp[0], zmp[1], 0.0])
            writer.append_data(renderer.render(data, Overlay(hull, z, com),
                                               _pelvis_lookat(model, data),
                                               frame_text(t, phase)))
            frames += 1
    except Exception as exc:  # noqa: BLE001 - reported to the parent, which walks on
        error = f"rendering failed after {frames} frames: {type(exc).__name__}: {exc}"
        try:  # drain, so that the parent's feeder never blocks on a full pipe
            while pickle.load(stdin) is not None:
                pass
        except Exception:  # noqa: BLE001
            pass
    finally:
        if writer is not None:
            try:
                writer.close()
            except Exception as exc:  # noqa: BLE001
                error = error or f"closing the MP4 failed: {exc}"
        if renderer is not None:
            renderer.close()
        try:
            pickle.dump((frames, error), stdout)
            stdout.flush()
        except OSError:
            pass  # the run is gone


def _render_main() -> None:
    """``python -m aaubot.viz.render``: the renderer process.  Its answer goes to the
    original stdout; anything a library prints to stdout goes to stderr instead."""
    import sys

    answer = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    _render_worker(sys.stdin.buffer, answer)
    answer.close()


# --- scenarios ------------------------------------------------------------------------------


@dataclass(frozen=True)
class JointTrajectory:
    """time_s (N,), phase names (N,), q_rad (N, 19) from a trajectory CSV."""

    time_s: np.ndarray
    phase: tuple[str, ...]
    q_rad: np.ndarray

    def at(self, t: float) -> np.ndarray:
        """Linear interpolation per joint, held at the ends."""
        return np.array([np.interp(t, self.time_s, self.q_rad[:, j])
                         for j in range(self.q_rad.shape[1])])


def read_trajectory_csv(path: Path) -> JointTrajectory:
    """Read a CSV with columns ``time_s, phase, q1_rad .. q19_rad`` (more are ignored;
    the format of :mod:`aaubot.gait.trajectory`)."""
    from aaubot.robot.joints import N_JOINTS

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"trajectory file {path} does not exist")
    cols = ["time_s", "phase"] + [f"q{i}_rad" for i in range(1, N_JOINTS + 1)]
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        missing = [c for c in cols if c not in (reader.fieldnames or [])]
        if missing:
            raise ConfigError(f"{path}: missing columns {missing}")
        t, ph, q = [], [], []
        for n, row in enumerate(reader, start=2):
            try:
                t.append(float(row["time_s"]))
                q.append([float(row[f"q{i}_rad"]) for i in range(1, N_JOINTS + 1)])
            except ValueError as exc:
                raise ConfigError(f"{path} line {n}: {exc}") from exc
            ph.append(row["phase"])
    if len(t) < 1:
        raise ConfigError(f"{path}: no rows")
    t_arr = np.array(t)
    if len(t_arr) > 1 and not np.all(np.diff(t_arr) > 0):
        raise ConfigError(f"{path}: time_s must increase strictly")
    return JointTrajectory(t_arr, tuple(ph), np.array(q))


def _phase_at(trajectory: JointTrajectory | None, t_s: float) -> str:
    """The trajectory's phase at ``t_s`` s after its start ('stand' without one)."""
    if trajectory is None:
        return "stand"
    k = int(np.searchsorted(trajectory.time_s, trajectory.time_s[0] + t_s, side="right")) - 1
    return trajectory.phase[max(0, min(k, len(trajectory.phase) - 1))]


def _support_side(phase: str) -> str:
    from aaubot.dynamics.phases import SupportPhase

    return SupportPhase.parse(phase).side


def simulate_frames(robot, seconds: float, fps: float,
                    trajectory: JointTrajectory | None = None) -> Iterator[tuple[float, object]]:
    """Run the robot in profile-position mode (zero pose, or the trajectory with the
    profile velocity at the Table 5.2 limit and 50 rad/s^2), yielding (time, robot) at
    the frame rate."""
    from aaubot.robot.joints import N_JOINTS, Joint
    from aaubot.sim.robot import position_command

    if trajectory is not None:
        vmax = robot.desc.max_velocity_rad_s
        for j in Joint:
            if robot.desc.joint(j).actuated:
                robot.set_profile(j, vmax[j.index], 50.0, 50.0)
    n = int(round(seconds / robot.control_period_s))
    every = max(1, int(round(1.0 / (fps * robot.control_period_s))))
    t0 = 0.0 if trajectory is None else float(trajectory.time_s[0])
    for k in range(n + 1):
        target = np.zeros(N_JOINTS) if trajectory is None else trajectory.at(t0 + robot.time_s)
        robot.write(position_command(target))
        if k % every == 0:
            yield robot.time_s, robot
        if k < n:
            robot.step()


def render_scenario(output: Path, trajectory_csv: Path | None = None,
                    seconds: float | None = None, fps: float = 30.0, width: int = 640,
                    height: int = 480, config=None) -> Path:
    """Render the zero-pose stand, or a trajectory, to ``output`` (.png: the last frame;
    .mp4: the whole run)."""
    from dataclasses import replace

    from aaubot.sim.robot import SimConfig, VirtualRobot

    output = Path(output)
    suffix = output.suffix.lower()
    if suffix not in (".png", ".mp4"):
        raise ConfigError(f"output must end in .png or .mp4, not {output.name!r}")
    config = config or SimConfig()
    traj = None
    q0 = None
    if trajectory_csv is not None:
        traj = read_trajectory_csv(trajectory_csv)
        q0 = traj.q_rad[0]
        config = replace(config, support=_support_side(traj.phase[0]))
        if seconds is None:
            seconds = float(traj.time_s[-1] - traj.time_s[0])
    seconds = 3.0 if seconds is None else seconds
    robot = VirtualRobot(config, q0_rad=q0)
    renderer = OffscreenRenderer(robot.model, width, height)
    import imageio.v2 as imageio

    output.parent.mkdir(parents=True, exist_ok=True)
    try:
        if suffix == ".png":
            frame = None
            for _, r in simulate_frames(robot, seconds, fps, traj):
                frame = r
            img = renderer.render(frame.data, overlay_of(frame),
                                  _pelvis_lookat(frame.model, frame.data),
                                  frame_text(frame.time_s, _phase_at(traj, frame.time_s)))
            imageio.imwrite(output, img)
        else:
            writer = imageio.get_writer(output, fps=fps, codec="libx264", quality=7,
                                        macro_block_size=8, ffmpeg_params=_FAST_X264)
            try:
                for t, r in simulate_frames(robot, seconds, fps, traj):
                    writer.append_data(renderer.render(r.data, overlay_of(r),
                                                       _pelvis_lookat(r.model, r.data),
                                                       frame_text(t, _phase_at(traj, t))))
            finally:
                writer.close()
    finally:
        renderer.close()
    return output


__all__ = ["JointTrajectory", "OffscreenRenderer", "Overlay", "VideoRecorder", "frame_text",
           "loaded_feet_hull_xy", "overlay_of", "parse_video_size", "read_trajectory_csv",
           "render_scenario", "simulate_frames", "support_polygon_xy"]


if __name__ == "__main__":
    _render_main()
