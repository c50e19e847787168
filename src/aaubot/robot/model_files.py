"""Where the generated model files live, and how to (re)generate and load them.

``models/aaubot1.urdf`` and ``models/aaubot1.xml`` are checked in for users of other tools;
a test fails when they are stale.  Code inside the package generates them in memory from
the description, so a changed description never meets an old file.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

from aaubot.robot.description import RobotDescription, default_description
from aaubot.robot.mjcf import to_mjcf
from aaubot.robot.urdf import to_urdf

REPO_MODELS_DIR = Path(__file__).resolve().parents[3] / "models"
URDF_NAME = "aaubot1.urdf"
MJCF_NAME = "aaubot1.xml"


@cache
def urdf_text(desc: RobotDescription | None = None) -> str:
    return to_urdf(desc or default_description())


@cache
def mjcf_text(desc: RobotDescription | None = None) -> str:
    return to_mjcf(desc or default_description())


def export(urdf_path: Path | None, mjcf_path: Path | None,
           desc: RobotDescription | None = None) -> list[Path]:
    written = []
    for path, text in ((urdf_path, urdf_text(desc)), (mjcf_path, mjcf_text(desc))):
        if path is None:
            continue
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        written.append(path)
    return written
