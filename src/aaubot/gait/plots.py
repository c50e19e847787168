"""The seed's trajectory figures for a planned gait (seed Fig. 6.6-6.11), as PNG files.

=========  ============================================================  ================
file        content                                                        seed figure
=========  ============================================================  ================
phases      support phase over time                                        Fig. 6.6
zmp         GCoM and ZMP in x and y with the support polygon's extent      Fig. 6.7
x, y, z     ankles and waist ("torso") in x, y, z                          Fig. 6.8-6.10
angles      arms (joints 18, 19), waist joints 15-17, pelvis yaw          Fig. 6.11
top         footprints, support polygons, GCoM and ZMP from above          (Fig. 6.2 style)
=========  ============================================================  ================
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from aaubot.dynamics.phases import SupportPhase  # noqa: E402
from aaubot.robot.joints import Joint  # noqa: E402

RIGHT, LEFT, TORSO = "tab:green", "tab:red", "tab:blue"  # seed colours: right green, left red


def _band(ax, t, lo, hi, label):
    ax.fill_between(t, lo, hi, color="0.85", step="post", label=label)


def plot_gait(planned, stem: str | Path) -> list[Path]:
    """Write the figures for a :class:`~aaubot.gait.plan.PlannedGait`; returns the paths."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    e, s, task = planned.evaluation, planned.samples, planned.task
    t = e.time_s
    title = (f"{planned.params.preset} ({planned.params.method}), "
             f"{planned.params.speed_m_s:.3g} m/s, margin "
             f"{1000 * e.stability_margin_m[0]:.1f} mm ({e.scored_point})")
    out = []

    def save(fig, name):
        p = stem.parent / f"{stem.name}_{name}.png"
        fig.suptitle(title, fontsize=9)
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        out.append(p)

    # Fig. 6.6 phases
    fig, ax = plt.subplots(figsize=(9, 3))
    idx = np.array([task.segments[i].phase.seed_index for i in e.phase_index])
    ax.step(t, idx, where="post", color="k")
    used = sorted(set(idx.tolist()))
    ax.set_yticks(used, [SupportPhase(v).seed_name for v in used])
    ax.set_xlabel("time [s]")
    ax.set_ylabel("support phase")
    ax.grid(alpha=0.3)
    save(fig, "phases")
    # Fig. 6.7 GCoM/ZMP with the support polygon extent
    polys = {i: e.polygon(i, 0) for i in sorted(set(e.phase_index.tolist()))}
    ext = np.array([[polys[i][:, 0].min(), polys[i][:, 0].max(),
                     polys[i][:, 1].min(), polys[i][:, 1].max()] for i in e.phase_index])
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for k, (ax, name) in enumerate(zip(axes, "xy", strict=True)):
        _band(ax, t, ext[:, 2 * k], ext[:, 2 * k + 1], "support polygon extent")
        ax.plot(t, e.com_m[:, 0, k], color=TORSO, label="GCoM")
        if not np.all(np.isnan(e.zmp_m[:, 0, k])):
            ax.plot(t, e.zmp_m[:, 0, k], color="tab:orange", lw=0.8, label="ZMP")
        ax.set_ylabel(f"{name} [m]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    save(fig, "zmp")
    # Fig. 6.8-6.10 ankles and waist
    for k, name in enumerate("xyz"):
        fig, ax = plt.subplots(figsize=(9, 3.2))
        ax.plot(t, s.ankle_m["right"][:, 0, k], color=RIGHT, label="right ankle")
        ax.plot(t, s.ankle_m["left"][:, 0, k], color=LEFT, label="left ankle")
        ax.plot(t, s.waist_m[:, 0, k], color=TORSO, label="waist (torso)")
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"{name} [m]")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        save(fig, name)
    # Fig. 6.11 arm and torso angles
    fig, ax = plt.subplots(figsize=(9, 3.5))
    q = np.degrees(e.q_rad[:, 0])
    for j, c in ((Joint.RIGHT_SHOULDER_PITCH, RIGHT), (Joint.LEFT_SHOULDER_PITCH, LEFT)):
        ax.plot(t, q[:, j.index], color=c, label=f"{int(j)} {j.joint_name}")
    for j, ls in ((Joint.WAIST_YAW, "-"), (Joint.WAIST_ROLL, "--"), (Joint.WAIST_PITCH, ":")):
        ax.plot(t, q[:, j.index], color=TORSO, ls=ls, label=f"{int(j)} {j.joint_name}")
    yaw = np.degrees(np.arctan2(s.pelvis_rotation[:, 0, 1, 0], s.pelvis_rotation[:, 0, 0, 0]))
    ax.plot(t, yaw, color="k", lw=0.8, label="pelvis yaw (world)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("angle [deg]")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=7, ncol=2)
    save(fig, "angles")
    # Top view
    fig, ax = plt.subplots(figsize=(9, 4))
    for i in sorted(set(e.phase_index.tolist())):
        P = polys[i]
        ax.fill(P[:, 0], P[:, 1], alpha=0.08, color="purple")
    ax.plot(e.com_m[:, 0, 0], e.com_m[:, 0, 1], color=TORSO, label="GCoM")
    if not np.all(np.isnan(e.zmp_m[:, 0, 0])):
        ax.plot(e.zmp_m[:, 0, 0], e.zmp_m[:, 0, 1], color="tab:orange", lw=0.8, label="ZMP")
    for side, c in (("right", RIGHT), ("left", LEFT)):
        ax.plot(s.ankle_m[side][:, 0, 0], s.ankle_m[side][:, 0, 1], color=c, lw=0.8,
                label=f"{side} ankle")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    save(fig, "top")
    return out


__all__ = ["plot_gait"]
