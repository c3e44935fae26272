"""Viewpoint headings and red-arrow geometry for the composite images (paper §III-A).

Habitat convention (docs/conventions.md §0): y up, yaw counter-clockwise about +y, yaw 0 faces -z,
forward = ``(-sin yaw, 0, -cos yaw)``. So the yaw that faces a horizontal displacement ``(dx, dz)`` is
``atan2(-dx, -dz)``, and a *positive* relative yaw means the target is to the agent's LEFT.

A composite is the left, front and right 90° views side by side (relative headings +90°, 0°, -90°), so it
covers relative yaws in ``[-135°, +135°]``; a target outside that range has its arrow "outside the composite".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "yaw_towards",
    "wrap_angle",
    "TrajectoryHeadings",
    "trajectory_headings",
    "composite_half_extent_deg",
]


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap radians to ``(-pi, pi]``."""
    a = np.asarray(a, dtype=np.float64)
    out = np.mod(a + np.pi, 2 * np.pi) - np.pi
    return np.where(out <= -np.pi, out + 2 * np.pi, out)


def yaw_towards(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Yaw (radians, Habitat convention) that faces from ``src`` [..., 3] to ``dst`` [..., 3]."""
    d = np.asarray(dst, dtype=np.float64) - np.asarray(src, dtype=np.float64)
    return np.arctan2(-d[..., 0], -d[..., 2])


def composite_half_extent_deg(hfov_deg: float = 90.0) -> float:
    """Half the horizontal field covered by the left/front/right composite: 90 + hfov/2 (135° at 90° HFOV)."""
    return 90.0 + hfov_deg / 2.0


@dataclass(frozen=True)
class TrajectoryHeadings:
    """Per-viewpoint headings of one trajectory of ``n`` viewpoints.

    Attributes:
        yaws: ``[n]`` heading (radians) of each composite: v0 = the episode's start heading (or facing v1 after
            a backward first move), v_i>0 = direction of arrival from v_{i-1}.
        rel_next: ``[n-1]`` relative yaw (radians, + = left) of the next viewpoint seen from viewpoint i.
        turn_around: the first move was backward (v1 outside v0's composite): v0 was re-oriented to face v1
            and the answers get "Turn around, " prepended.
        arrow_out_of_view: indices i > 0 whose next viewpoint falls outside the composite (trajectory dropped).
    """

    yaws: np.ndarray
    rel_next: np.ndarray
    turn_around: bool
    arrow_out_of_view: tuple[int, ...]

    @property
    def keep(self) -> bool:
        """False when the trajectory must be dropped (an arrow outside the composite after v0)."""
        return len(self.arrow_out_of_view) == 0


def trajectory_headings(
    positions: np.ndarray, start_yaw: float, *, hfov_deg: float = 90.0
) -> TrajectoryHeadings:
    """Headings and edge cases of a trajectory, exactly as the paper's §III-A.

    Args:
        positions: ``[n, 3]`` viewpoint positions (n >= 2).
        start_yaw: the episode's start heading (radians) at v0.
        hfov_deg: horizontal FOV of each of the three views (90° in the paper).

    Returns:
        A :class:`TrajectoryHeadings`.

    Examples:
        >>> p = np.array([[0, 0, 0], [0, 0, 1.0], [1.0, 0, 1.0]])  # first move goes +z, i.e. behind yaw 0
        >>> h = trajectory_headings(p, 0.0)
        >>> h.turn_around, h.keep, round(float(np.degrees(h.yaws[0])))
        (True, True, 180)
    """
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 2:
        raise ValueError(f"positions must be [n>=2, 3], got shape {p.shape}")
    seg_yaw = yaw_towards(p[:-1], p[1:])  # [n-1] direction of each move
    yaws = np.empty(p.shape[0], dtype=np.float64)
    yaws[0] = float(start_yaw)
    yaws[1:] = seg_yaw  # heading at v_i (i>0) = direction of arrival
    half = np.radians(composite_half_extent_deg(hfov_deg))
    rel = wrap_angle(seg_yaw - yaws[:-1])  # [n-1] next viewpoint relative to the current heading
    turn_around = bool(abs(rel[0]) > half)
    if turn_around:  # paper: re-orient v0 to face v1 directly
        yaws[0] = seg_yaw[0]
        rel[0] = 0.0
    out = tuple(int(i) for i in np.nonzero(np.abs(rel[1:]) > half)[0] + 1)
    return TrajectoryHeadings(yaws=wrap_angle(yaws), rel_next=rel, turn_around=turn_around, arrow_out_of_view=out)
