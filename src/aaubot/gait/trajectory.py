"""Joint trajectories: the CSV the walking controller and the simulator read.

CSV (one row per control period, world frame of the start pose, see
:mod:`aaubot.gait.geometry`)::

    time_s,phase,q1_rad,...,q19_rad,gcom_x_m,gcom_y_m,zmp_x_m,zmp_y_m

``phase`` is the seed's support-phase name (``DSP-L``, ``SSP-R``, ... seed eq. 5.35),
``q1_rad..q19_rad`` the seed joint angles (order and sign convention of Table 5.5/5.3).
A sidecar ``<name>.meta.json`` holds the parameters, the scores and the frame definition.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aaubot.dynamics.phases import SupportPhase
from aaubot.errors import ConfigError
from aaubot.robot.joints import N_JOINTS

HEADER = (["time_s", "phase"] + [f"q{i}_rad" for i in range(1, N_JOINTS + 1)]
          + ["gcom_x_m", "gcom_y_m", "zmp_x_m", "zmp_y_m"])
FRAME = ("world frame of the start pose: origin on the ground midway between the two toe "
         "joints, x forward, y left, z up")


@dataclass(frozen=True)
class Trajectory:
    """A sampled joint trajectory with its support phase, GCoM and ZMP (world, SI)."""

    time_s: np.ndarray  # (N,)
    phases: tuple[SupportPhase, ...]  # (N,)
    q_rad: np.ndarray  # (N, 19) seed order and signs
    gcom_m: np.ndarray  # (N, 2)
    zmp_m: np.ndarray  # (N, 2)
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.time_s)
        if self.q_rad.shape != (n, N_JOINTS):
            raise ValueError(f"q_rad must be ({n}, {N_JOINTS}), got {self.q_rad.shape}")
        if len(self.phases) != n or self.gcom_m.shape != (n, 2) or self.zmp_m.shape != (n, 2):
            raise ValueError("phases, gcom_m and zmp_m must have one row per sample")
        if n > 1 and not np.all(np.diff(self.time_s) > 0):
            raise ValueError("time_s must increase strictly")

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def period_s(self) -> float:
        return float(np.median(np.diff(self.time_s)))

    def qd_rad_s(self) -> np.ndarray:
        return np.gradient(self.q_rad, self.time_s, axis=0)

    def to_csv(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(HEADER)
            for i in range(len(self.time_s)):
                w.writerow([f"{self.time_s[i]:.6f}", self.phases[i].seed_name]
                           + [f"{v:.9f}" for v in self.q_rad[i]]
                           + [f"{v:.6f}" for v in self.gcom_m[i]]
                           + [f"{v:.6f}" for v in self.zmp_m[i]])
        meta = dict(self.meta)
        meta.setdefault("frame", FRAME)
        meta_path = path.with_suffix(".meta.json")
        meta_path.write_text(json.dumps(_jsonable(meta), indent=2, allow_nan=False) + "\n")
        return path


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        return float(x) if np.isfinite(x) else None
    return x


def load_csv(path: str | Path) -> Trajectory:
    """Read a trajectory CSV (and its ``.meta.json`` if present)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"no trajectory file {path}")
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    if not rows or rows[0] != HEADER:
        raise ConfigError(f"{path}: header must be {','.join(HEADER)}")
    body = rows[1:]
    if not body:
        raise ConfigError(f"{path}: no samples")
    try:
        num = np.array([[float(r[0])] + [float(v) for v in r[2:]] for r in body])
    except (ValueError, IndexError) as exc:
        raise ConfigError(f"{path}: malformed row ({exc})") from exc
    phases = tuple(SupportPhase.parse(r[1]) for r in body)
    meta_path = path.with_suffix(".meta.json")
    meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    return Trajectory(num[:, 0], phases, num[:, 1:1 + N_JOINTS],
                      num[:, 1 + N_JOINTS:3 + N_JOINTS], num[:, 3 + N_JOINTS:5 + N_JOINTS],
                      meta)


__all__ = ["FRAME", "HEADER", "Trajectory", "load_csv"]
