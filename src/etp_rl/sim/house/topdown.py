"""Top-down map pictures (PNG) of a house, a trajectory and its reference path; and panorama strips.

Map frame: x to the right, z downwards, so yaw 0 (facing -z) points up the page.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from etp_rl.sim.house.catalog import ROOM_STYLES
from etp_rl.sim.house.layout import House

__all__ = ["draw_house", "save_panorama_strip", "save_topdown"]


def draw_house(ax, house: House, label_objects: bool = True) -> None:
    """Draw floors (by room type), walls, doors, objects and room labels on a matplotlib axis."""
    from matplotlib.patches import Rectangle

    for r in house.rooms:
        x0, z0, x1, z1 = r.rect
        c = np.asarray(ROOM_STYLES[r.type].floor_rgb) / 255.0
        ax.add_patch(Rectangle((x0, z0), x1 - x0, z1 - z0, color=0.55 * c + 0.45, zorder=0))
    for o in sorted(house.objects, key=lambda o: o.box[4] > 0.05):
        x0, _, z0, x1, y1, z1 = o.box
        face = np.asarray(o.rgb) / 255.0
        ax.add_patch(Rectangle((x0, z0), x1 - x0, z1 - z0, facecolor=face, edgecolor="k", lw=0.4,
                               alpha=0.5 if y1 < 0.05 else 0.95, zorder=1 if y1 < 0.05 else 2))
        if label_objects and y1 >= 0.05 and o.category not in ("painting", "mirror", "window", "chair"):
            ax.text(0.5 * (x0 + x1), 0.5 * (z0 + z1), o.category, fontsize=4.5, ha="center", va="center", zorder=5,
                    color="k" if face.mean() > 0.45 else "w")
    for b, k in zip(house.boxes, house.box_kind):
        if k == 0:
            ax.add_patch(Rectangle((b[0], b[2]), b[3] - b[0], b[5] - b[2], color="#222222", zorder=3))
        elif k == 1:
            ax.add_patch(Rectangle((b[0], b[2]), b[3] - b[0], b[5] - b[2], color="#b08050", zorder=3))
    for r in house.rooms:
        cx, cz = r.centre
        ax.text(cx, cz - 0.35, r.type, fontsize=7, ha="center", va="center", weight="bold", zorder=6,
                bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.7})
    W, D = house.size
    ax.set_xlim(-0.3, W + 0.3)
    ax.set_ylim(D + 0.3, -0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")


def save_topdown(path: str | Path, house: House, trajectory: np.ndarray | None = None,
                 reference_path: np.ndarray | None = None, title: str | None = None,
                 instruction: str | None = None) -> Path:
    """Write a top-down PNG; ``trajectory`` [T,3] (blue) and ``reference_path`` [P,3] (green) optional."""
    import matplotlib

    matplotlib.use("Agg")
    import textwrap

    import matplotlib.pyplot as plt

    W, D = house.size
    fw, fh = max(4.0, 0.55 * W), max(3.2, 0.55 * D) + 0.4
    lines = textwrap.wrap(instruction, width=int(fw * 17)) if instruction else []
    text_h = 0.11 * len(lines) + (0.15 if lines else 0.0)
    fig = plt.figure(figsize=(fw, fh + text_h), dpi=140)
    ax = fig.add_axes((0.1, (text_h + 0.35) / (fh + text_h), 0.86, (fh - 0.75) / (fh + text_h)))
    draw_house(ax, house)
    if reference_path is not None and len(reference_path):
        rp = np.asarray(reference_path)
        ax.plot(rp[:, 0], rp[:, 2], "-o", color="#10a010", lw=2, ms=4, zorder=7, label="reference path")
        ax.plot(rp[-1, 0], rp[-1, 2], "*", color="#10a010", ms=14, zorder=8)
    if trajectory is not None and len(trajectory):
        tr = np.asarray(trajectory)
        ax.plot(tr[:, 0], tr[:, 2], "-", color="#2050e0", lw=1.5, zorder=7, label="trajectory")
        ax.plot(tr[0, 0], tr[0, 2], "s", color="#2050e0", ms=6, zorder=8)
    if trajectory is not None or reference_path is not None:
        ax.legend(loc="lower right", fontsize=6)
    ax.set_title(title or house.house_id, fontsize=8)
    if lines:
        fig.text(0.02, 0.02 / (fh + text_h), "\n".join(lines), fontsize=6, va="bottom", family="sans-serif")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def save_panorama_strip(path: str | Path, rgb: np.ndarray, depth: np.ndarray | None = None,
                        depth_max_m: float = 10.0) -> Path:
    """Write the 12 views side by side (view 0 = agent heading, then counter-clockwise), depth below.

    ``rgb`` [12,3,H,W] uint8, ``depth`` [12,1,H,W] metres.
    """
    from PIL import Image

    rgb = np.asarray(rgb)
    strip = np.concatenate([v.transpose(1, 2, 0) for v in rgb], axis=1)
    if depth is not None:
        d = np.concatenate([v[0] for v in np.asarray(depth)], axis=1)
        d8 = (255 * (1 - np.clip(d / depth_max_m, 0, 1))).astype(np.uint8)
        strip = np.concatenate([strip, np.repeat(d8[..., None], 3, axis=2)], axis=0)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(strip).save(path)
    return path
