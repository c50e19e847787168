"""Offscreen rendering: PNG and MP4 with the support polygon, ZMP and CoM drawn."""

import numpy as np
import pytest

from aaubot.errors import ConfigError, DeviceError
from aaubot.robot.description import DEG
from aaubot.robot.joints import N_JOINTS, Joint
from aaubot.sim.robot import SimConfig, VirtualRobot, position_command
from aaubot.sim.sensors import SensorNoise
from aaubot.viz import render


def _renderer(robot, w=320, h=240):
    try:
        return render.OffscreenRenderer(robot.model, w, h)
    except DeviceError as exc:  # only when the EGL/Mesa libraries are absent
        pytest.skip(f"no offscreen OpenGL here: {exc}")


def _dominant(img, channel, margin=60):
    """Pixels whose ``channel`` (0 r, 1 g, 2 b) exceeds both others by ``margin``: the
    overlay colours are saturated, the robot grey and the floor grey-blue (spread < 30)."""
    x = img.astype(int)
    others = [c for c in range(3) if c != channel]
    return int(np.sum((x[..., channel] - x[..., others[0]] > margin)
                      & (x[..., channel] - x[..., others[1]] > margin)))


def test_overlay_colours_appear_only_when_drawn():
    robot = VirtualRobot(SimConfig(noise=SensorNoise.none()))
    robot.write(position_command(np.zeros(N_JOINTS)))
    robot.step(25)
    r = _renderer(robot, 640, 480)
    try:
        cam = robot.ground_truth().com_m
        plain = r.render(robot.data, None, cam)
        ov = render.overlay_of(robot)
        drawn = r.render(robot.data, ov, cam)
    finally:
        r.close()
    assert plain.shape == (480, 640, 3) and plain.dtype == np.uint8
    # both feet loaded: the hull spans both soles (8 box corners -> 4..8 vertices)
    assert ov.support_polygon_xy is not None and 4 <= len(ov.support_polygon_xy) <= 8
    # green polygon, blue CoM, red ZMP: absent from the plain frame (< 5 px of stray
    # colour), present when drawn (at 640 x 480 the polygon covers ~300 px, the CoM ball
    # ~100 px, the ZMP disc ring around the GCoM marker ~35 px; thresholds at a third)
    for channel, least in ((1, 100), (2, 35), (0, 12)):
        assert _dominant(plain, channel) < 5
        assert _dominant(drawn, channel) > least


def test_support_polygon_contains_the_zmp_when_standing():
    from scipy.spatial import Delaunay

    robot = VirtualRobot(SimConfig(noise=SensorNoise.none()))
    robot.write(position_command(np.zeros(N_JOINTS)))
    robot.step(50)
    ov = render.overlay_of(robot)
    assert Delaunay(ov.support_polygon_xy).find_simplex(ov.zmp_m[:2]) >= 0


def test_render_png_and_mp4_of_a_trajectory(tmp_path):
    import imageio.v3 as iio

    csv = tmp_path / "arm.csv"
    cols = ["time_s", "phase"] + [f"q{i}_rad" for i in range(1, N_JOINTS + 1)]
    rows = [",".join(cols)]
    for k in range(11):
        q = np.zeros(N_JOINTS)
        q[Joint.LEFT_SHOULDER_PITCH.index] = -20 * DEG * k / 10
        rows.append(",".join([f"{0.05 * k:.3f}", "DSP-L"] + [f"{x:.6f}" for x in q]))
    csv.write_text("\n".join(rows) + "\n")
    traj = render.read_trajectory_csv(csv)
    assert traj.q_rad.shape == (11, N_JOINTS) and traj.phase[0] == "DSP-L"
    try:
        png = render.render_scenario(tmp_path / "a.png", csv, width=160, height=120,
                                     config=SimConfig(noise=SensorNoise.none()))
        mp4 = render.render_scenario(tmp_path / "a.mp4", csv, fps=20, width=160, height=120,
                                     config=SimConfig(noise=SensorNoise.none()))
    except DeviceError as exc:
        pytest.skip(f"no offscreen OpenGL here: {exc}")
    assert iio.imread(png).shape == (120, 160, 3)
    frames = iio.imread(mp4, index=None)
    # 0.5 s at 20 fps: frames at t = 0, 0.05, ... 0.5 -> 11 (the codec keeps them all)
    assert frames.shape[0] == 11 and frames.shape[1:3] == (120, 160)


def test_bad_trajectory_files_are_named(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,phase,q1_rad\n0,DSP-L,0\n")
    with pytest.raises(ConfigError, match="missing columns"):
        render.read_trajectory_csv(bad)
    with pytest.raises(ConfigError, match="does not exist"):
        render.read_trajectory_csv(tmp_path / "nope.csv")


def test_video_recorder_tracks_the_pelvis_and_writes_time_and_phase(tmp_path):
    """Issue 14's video: frames rendered in a second process from recorded states, at the
    size asked for; the camera follows the pelvis (the robot stays in the picture 3 m
    away) and the caption (white text top left) is drawn."""
    import imageio.v2 as imageio
    import numpy as np

    from aaubot.sim.model import variant_xml
    from aaubot.sim.robot import VirtualRobot
    from aaubot.viz.render import VideoRecorder, parse_video_size

    robot = VirtualRobot()
    w, h = parse_video_size("320x240")
    rec = VideoRecorder(variant_xml(robot.config.variant, robot.desc), tmp_path / "v.mp4",
                        w, h, 10.0, robot.index.foot_geoms)
    q = robot.data.qpos.copy()
    gt = robot.ground_truth()
    for dx in (0.0, 3.0):
        qq = q.copy()
        qq[0] += dx
        rec.add(1.5, "SSP_L", qq, 300.0, 0.0, gt.zmp_m, gt.com_m + [dx, 0, 0])
    frames, error = rec.close()
    assert (frames, error) == (2, None)
    imgs = [f for f in imageio.get_reader(tmp_path / "v.mp4")]
    assert imgs[0].shape == (240, 320, 3)
    for img in imgs:
        # the grey robot in the middle third of the picture, wherever it stands
        centre = img[:, w // 3: 2 * w // 3].astype(int)
        grey = (np.abs(centre - centre.mean(axis=2, keepdims=True)).max(axis=2) < 12) & \
            (centre.mean(axis=2) > 110)
        assert grey.sum() > 500
        assert (img[:30, :90].min(axis=2) > 200).sum() > 20  # caption pixels, top left


def test_video_size_must_be_w_x_h_pixels():
    from aaubot.errors import ConfigError
    from aaubot.viz.render import parse_video_size

    assert parse_video_size("1280x720") == (1280, 720)
    for bad in ("1280", "axb", "8x8", "5000x100"):
        with pytest.raises(ConfigError):
            parse_video_size(bad)


def test_video_recorder_does_not_run_the_callers_script_again(tmp_path):
    """A user's script without a ``__main__`` guard: before, the renderer was a
    ``multiprocessing`` spawn child, which imports the caller's ``__main__`` again, so the
    script's top level (here: one line appended to a file; in the bench: a whole walk) ran
    twice.  Now it runs once, and the video is written."""
    import subprocess
    import sys

    script = tmp_path / "user_script.py"
    marker = tmp_path / "runs.txt"
    script.write_text(f"""
from pathlib import Path
from aaubot.sim.model import variant_xml
from aaubot.sim.robot import VirtualRobot
from aaubot.viz.render import VideoRecorder

with open({str(marker)!r}, "a") as f:
    f.write("run\\n")
robot = VirtualRobot()
xml = variant_xml(robot.config.variant, robot.desc)
rec = VideoRecorder(xml, Path({str(tmp_path)!r}) / "v.mp4", 64, 48, 10.0, robot.index.foot_geoms)
gt = robot.ground_truth()
rec.add(0.0, "DSP", robot.data.qpos, 300.0, 300.0, gt.zmp_m, gt.com_m)
print(rec.close())
""")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         timeout=120, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "(1, None)"
    assert marker.read_text().splitlines() == ["run"]
