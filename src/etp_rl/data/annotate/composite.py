"""Composite viewpoint images: left | front | right 90° views stitched, red arrow to the next viewpoint.

Paper §III-A: "we horizontally stitch the left, front, and right monocular views (90° FOV for each image) in
order [...] we superimpose a red arrow on the image pointing towards the next viewpoint". With the simulator's
12-view panorama (headings 0°, 30°, ..., 330° counter-clockwise, view 0 = agent heading) the left, front and
right views are views 3, 0 and 9.

The arrow is drawn in one vectorised pass over all composites of a trajectory: its tip sits in the image
column where the next viewpoint's direction projects (pinhole model per view) a little below the horizon, its
tail at the bottom of the image, leaning towards the centre like a floor arrow.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["PANORAMA_LEFT_FRONT_RIGHT", "select_lfr_views", "arrow_columns", "make_composites", "save_png"]

PANORAMA_LEFT_FRONT_RIGHT = (3, 0, 9)  # view indices in a 12-view CCW panorama: +90°, 0°, -90°


def select_lfr_views(views: np.ndarray) -> np.ndarray:
    """Pick left/front/right from ``[n, V, 3, H, W]`` uint8: V=12 (panorama) or V=3 (already L, F, R)."""
    v = np.asarray(views)
    if v.ndim != 5 or v.shape[2] != 3:
        raise ValueError(f"views must be [n, V, 3, H, W] RGB, got shape {v.shape}")
    if v.shape[1] == 12:
        return v[:, list(PANORAMA_LEFT_FRONT_RIGHT)]
    if v.shape[1] == 3:
        return v
    raise ValueError(f"views must hold 12 panorama views or 3 (left, front, right), got V={v.shape[1]}")


def arrow_columns(rel_yaw: np.ndarray, width: int, hfov_deg: float = 90.0) -> np.ndarray:
    """Composite column (float pixels, 0..3W) where a relative yaw ``[n]`` (radians, + = left) projects.

    NaN stays NaN; yaws beyond the composite (|yaw| > 90° + hfov/2) are returned clipped to the border.
    """
    a = np.degrees(np.asarray(rel_yaw, dtype=np.float64))
    half = hfov_deg / 2.0
    view = np.where(a > half, 0, np.where(a >= -half, 1, 2))  # 0 left, 1 front, 2 right
    centre = np.array([90.0, 0.0, -90.0])[view]
    off = np.clip(a - centre, -half, half)
    x = width / 2.0 * (1.0 - np.tan(np.radians(off)) / np.tan(np.radians(half)))
    return np.where(np.isnan(a), np.nan, view * width + x)


def make_composites(
    views: np.ndarray,
    rel_next: np.ndarray,
    *,
    hfov_deg: float = 90.0,
    arrow_rgb: tuple[int, int, int] = (255, 0, 0),
    tip_row_frac: float = 0.58,
) -> np.ndarray:
    """Stitch the composites of a trajectory and draw the red arrows.

    Args:
        views: ``[n, V, 3, H, W]`` uint8, V = 12 (panorama) or 3 (left, front, right).
        rel_next: ``[n]`` relative yaw (radians, + = left) of the next viewpoint; NaN = no arrow (last viewpoint).
        hfov_deg: HFOV of each view.
        arrow_rgb: arrow colour.
        tip_row_frac: arrow tip row as a fraction of the image height (0.5 = horizon).

    Returns:
        ``[n, H, 3W, 3]`` uint8 composites (HWC, ready for PNG).
    """
    lfr = select_lfr_views(views)  # [n, 3, 3, H, W]
    n, _, _, h, w = lfr.shape
    comp = np.ascontiguousarray(lfr.transpose(0, 3, 1, 4, 2).reshape(n, h, 3 * w, 3))  # [n, H, 3W, 3]
    rel = np.asarray(rel_next, dtype=np.float64).reshape(n)
    has = ~np.isnan(rel)
    if not has.any():
        return comp
    tip_x = arrow_columns(np.where(has, rel, 0.0), w, hfov_deg)  # [n]
    tip = np.stack([np.full(n, tip_row_frac * (h - 1)), tip_x], -1)  # [n, 2] (row, col)
    tail = np.stack([np.full(n, 0.97 * (h - 1)), tip_x + 0.3 * (1.5 * w - tip_x)], -1)
    d = tip - tail
    length = np.linalg.norm(d, axis=-1, keepdims=True).clip(min=1e-6)
    u = d / length  # [n, 2] unit direction tail -> tip
    perp = np.stack([-u[:, 1], u[:, 0]], -1)
    thick = max(1.5, h / 45.0)
    head_len = np.minimum(max(4.0, h / 9.0), 0.6 * length[:, 0])  # [n]
    base = tip - u * head_len[:, None]  # [n, 2] centre of the head's base
    rr, cc = np.meshgrid(np.arange(h, dtype=np.float64), np.arange(3 * w, dtype=np.float64), indexing="ij")
    pts = np.stack([rr, cc], -1)[None]  # [1, H, 3W, 2]
    # shaft: distance to the segment tail -> base
    rel_p = pts - tail[:, None, None]
    seg = (base - tail)[:, None, None]
    t = np.clip((rel_p * seg).sum(-1) / (seg * seg).sum(-1).clip(min=1e-6), 0.0, 1.0)
    shaft = np.linalg.norm(rel_p - t[..., None] * seg, axis=-1) <= thick
    # head: triangle (tip, base +- perp * width), via the signs of the three edge functions
    hw = (head_len * 0.6)[:, None]
    a, b, c = tip, base + perp * hw, base - perp * hw

    def edge(p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        p0, p1 = p0[:, None, None], p1[:, None, None]
        return (p1[..., 0] - p0[..., 0]) * (pts[..., 1] - p0[..., 1]) - (p1[..., 1] - p0[..., 1]) * (
            pts[..., 0] - p0[..., 0]
        )

    e1, e2, e3 = edge(a, b), edge(b, c), edge(c, a)
    head = ((e1 >= 0) & (e2 >= 0) & (e3 >= 0)) | ((e1 <= 0) & (e2 <= 0) & (e3 <= 0))
    mask = (shaft | head) & has[:, None, None]  # [n, H, 3W]
    comp[mask] = np.asarray(arrow_rgb, dtype=np.uint8)
    return comp


def save_png(path: str | Path, image: np.ndarray) -> None:
    """Write one ``[H, W, 3]`` uint8 image as PNG (parents created)."""
    from PIL import Image

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.asarray(image, dtype=np.uint8)).save(p)
