"""Plots of a walk, the equivalents of the seed's Fig. 8.2 and 8.3.

* :func:`plot_joints` (Fig. 8.2): (a) the measured (true) angles of the 17 actuated joints,
  (b) their errors against the commanded reference, in degrees.
* :func:`plot_zmp` (Fig. 8.3): the ZMP reference against the measured (true, CoP of the
  floor contacts) and the estimated (FTS, eq. 7.43-7.45) ZMP in x and y, and the errors of
  both against the reference.

Matplotlib with the Agg backend (no display needed).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from aaubot.robot.joints import ACTUATED


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_joints(time_s: np.ndarray, q_true_rad: np.ndarray, q_cmd_rad: np.ndarray,
                path: Path, title: str = "") -> Path:
    plt = _plt()
    fig, ax = plt.subplots(2, 1, figsize=(11, 8), sharex=True)
    cmap = plt.get_cmap("tab20")
    for n, j in enumerate(ACTUATED):
        c = cmap(n % 20)
        ax[0].plot(time_s, np.degrees(q_true_rad[:, j.index]), color=c, lw=0.8,
                   label=f"{int(j)} {j.joint_name}")
        ax[1].plot(time_s, np.degrees(q_true_rad[:, j.index] - q_cmd_rad[:, j.index]),
                   color=c, lw=0.8)
    ax[0].set_ylabel("measured angle (deg)")
    ax[0].set_title("(a) measured joint angles" + (f" -- {title}" if title else ""))
    ax[1].set_ylabel("error (deg)")
    ax[1].set_xlabel("time (s)")
    ax[1].set_title("(b) error between the measured angle and the trajectory")
    ax[0].legend(fontsize=6, ncol=4, loc="upper right")
    for a in ax:
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_zmp(time_s: np.ndarray, zmp_ref_m: np.ndarray, zmp_true_m: np.ndarray,
             zmp_est_m: np.ndarray, path: Path, title: str = "") -> Path:
    plt = _plt()
    fig, ax = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    for k, axis in enumerate("xy"):
        a = ax[0, k]
        a.plot(time_s, zmp_ref_m[:, k], "k-", lw=1.2, label="reference")
        a.plot(time_s, zmp_true_m[:, k], "C3-", lw=0.6, label="measured (true CoP)")
        a.plot(time_s, zmp_est_m[:, k], "C0-", lw=0.6, alpha=0.8, label="estimated (FTS)")
        a.set_ylabel(f"ZMP {axis} (m)")
        a.set_title(f"({'ac'[k]}) ZMP {axis}" + (f" -- {title}" if title and k == 0 else ""))
        a.legend(fontsize=7)
        b = ax[1, k]
        b.plot(time_s, 100 * (zmp_true_m[:, k] - zmp_ref_m[:, k]), "C3-", lw=0.6,
               label="measured - reference")
        b.plot(time_s, 100 * (zmp_est_m[:, k] - zmp_ref_m[:, k]), "C0-", lw=0.6, alpha=0.8,
               label="estimated - reference")
        b.set_ylabel(f"error {axis} (cm)")
        b.set_xlabel("time (s)")
        b.set_title(f"({'bd'[k]}) ZMP {axis} error")
        b.legend(fontsize=7)
    for a in ax.ravel():
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


__all__ = ["plot_joints", "plot_zmp"]
