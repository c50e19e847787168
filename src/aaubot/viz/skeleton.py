"""Skeleton plot of a configuration, like the seed's Fig. 4.14 / 5.13(b): joints red, link
CoMs black, links as grey lines, the support polygon and GCoM on the ground."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from aaubot.kinematics.batch import BatchKinematics  # noqa: E402
from aaubot.kinematics.support import support_polygon  # noqa: E402


def plot_skeleton(q_rad: np.ndarray, support: str, out: Path, title: str | None = None,
                  kin: BatchKinematics | None = None) -> Path:
    kin = kin or BatchKinematics()
    st = kin.on_support(np.asarray(q_rad)[None], support)
    P, C = st.link_position_m[0], st.link_com_m[0]
    fig = plt.figure(figsize=(7, 8))
    ax = fig.add_subplot(111, projection="3d")
    for k, parent in enumerate(kin.parent):
        if parent is not None:
            seg = np.array([P[parent], P[k]])
            ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color="0.5", lw=2)
    for side in ("right", "left"):
        foot = kin.foot_link[side]
        heel = P[foot] + st.link_rotation[0, foot] @ np.array(
            [kin.desc.foot.heel_x_m, 0.0, kin.desc.foot.sole_z_m])
        sole = st.sole_position_m[side][0]
        ax.plot(*np.array([P[foot], heel, sole, P[foot]]).T, color="0.5", lw=1.5)
    ax.scatter(*st.joint_position_m[0].T, color="red", s=25, label="joints")
    ax.scatter(*C.T, color="black", s=12, label="link CoMs")
    com = st.com_m[0]
    ax.scatter(*com, color="blue", s=60, marker="*", label="CoM")
    phase = "SSP-R" if support == "right" else "SSP-L"
    poly = support_polygon(phase, (st.sole_position_m["right"][0], st.sole_rotation["right"][0]),
                           (st.sole_position_m["left"][0], st.sole_rotation["left"][0]))
    closed = np.vstack([poly, poly[:1]])
    ax.plot(closed[:, 0], closed[:, 1], 0 * closed[:, 0], color="purple", label="support area")
    ax.scatter(com[0], com[1], 0.0, color="blue", marker="x", s=40, label="GCoM")
    lo, hi = P.min(axis=0), P.max(axis=0)
    mid, span = (lo + hi) / 2, (hi - lo).max() / 2 + 0.05
    ax.set_xlim(mid[0] - span, mid[0] + span)
    ax.set_ylim(mid[1] - span, mid[1] + span)
    ax.set_zlim(0, 2 * span)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(title or f"AAU-BOT1, support {support} (origin: support toe joint)")
    ax.legend(loc="upper left", fontsize=8)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
