"""Waypoint-predictor protocol and the batched candidate record (docs/architecture.md §4.2, docs/reference.md §2).

A predictor proposes at most ``max_candidates`` (5) navigable waypoints around each of K agents. Input is
whatever the backend offers: the rendered panorama (``views``, house world: depth views) or the simulator
itself (``sim``, e.g. the graph-oracle predictor reads the true neighbours of ``MP3DGraphSim``). Output is a
padded :class:`Candidates` batch.

Conventions (docs/conventions.md §5.1): heatmap angle bin a is 3·a degrees CLOCKWISE from the agent
heading; distance bin k is (k+1)·0.25 m. A candidate carries its counter-clockwise relative yaw
``angle_cc = (2π − a·2π/120) mod 2π`` (the controller's angle), its distance, and the counter-clockwise view
index ``(12 − ⌊(a+5)/10⌋) mod 12`` whose features it inherits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import torch

from etp_rl.perception.base import PanoramaViews
from etp_rl.sim.base import Simulator

__all__ = [
    "Candidates", "WaypointPredictor", "NUM_ANGLE_BINS", "NUM_DIST_BINS", "DIST_BIN_M", "MAX_CANDIDATES",
    "bins_to_candidates", "candidate_world_positions",
]

NUM_ANGLE_BINS = 120  # 3 deg each, clockwise from the heading
NUM_DIST_BINS = 12  # bin k = (k+1)·0.25 m
DIST_BIN_M = 0.25
MAX_CANDIDATES = 5


@dataclass
class Candidates:
    """Padded candidates of K agents, C <= 5 slots each.

    Attributes:
        angle_cc: [K,C] float, relative yaw counter-clockwise from the agent heading, radians in [0, 2π).
        distance: [K,C] float metres.
        view: [K,C] int64 counter-clockwise view index 0..11 (whose features the candidate inherits).
        mask: [K,C] bool, real candidates (padding False; real ones first).
        positions: optional [K,C,3] exact world positions (graph backends); None -> estimated from the polar
            coordinates and the agent pose (``candidate_world_positions``).
    """

    angle_cc: torch.Tensor
    distance: torch.Tensor
    view: torch.Tensor
    mask: torch.Tensor
    positions: torch.Tensor | None = None

    def __post_init__(self) -> None:
        k, c = self.mask.shape
        for name in ("angle_cc", "distance", "view"):
            t = getattr(self, name)
            if t.shape != (k, c):
                raise ValueError(f"Candidates.{name} has shape {tuple(t.shape)}, expected {(k, c)}")
        if self.positions is not None and self.positions.shape != (k, c, 3):
            raise ValueError(f"Candidates.positions has shape {tuple(self.positions.shape)}, expected {(k, c, 3)}")

    @property
    def num_slots(self) -> int:
        return self.mask.shape[1]


@runtime_checkable
class WaypointPredictor(Protocol):
    """Proposes waypoint candidates. ``needs_views`` tells the env whether to render the panorama."""

    needs_views: bool
    max_candidates: int

    def __call__(
        self,
        sim: Simulator,
        idx: torch.Tensor,
        views: PanoramaViews | None,
        *,
        augment: bool = False,
        generator: torch.Generator | None = None,
    ) -> Candidates:
        """Candidates of agents ``idx`` [K]. ``augment`` samples within each peak's sector (training)."""
        ...


def bins_to_candidates(angle_bin: torch.Tensor, dist_bin: torch.Tensor, mask: torch.Tensor) -> Candidates:
    """Heatmap cells (angle bin [K,C], distance bin [K,C], mask [K,C]) -> :class:`Candidates` (docs/conventions.md §5.1)."""
    a = angle_bin.long()
    angle_cc = torch.remainder(2 * math.pi - a.float() * (2 * math.pi / NUM_ANGLE_BINS), 2 * math.pi)
    view = torch.remainder(12 - torch.div(a + 5, 10, rounding_mode="floor"), 12)
    dist = (dist_bin.float() + 1.0) * DIST_BIN_M
    return Candidates(angle_cc=angle_cc, distance=dist * mask, view=view * mask, mask=mask)


def candidate_world_positions(
    positions: torch.Tensor, yaws: torch.Tensor, angle_cc: torch.Tensor, distance: torch.Tensor
) -> torch.Tensor:
    """World positions [K,C,3] of polar candidates around agents at ``positions`` [K,3] / ``yaws`` [K].

    yaw' = yaw + angle_cc; x' = x − d·sin yaw', z' = z − d·cos yaw', y' = y (docs/conventions.md §5.1, ``estimate_cand_pos``).
    """
    th = yaws[:, None] + angle_cc
    out = positions[:, None, :].expand(-1, angle_cc.shape[1], 3).clone()
    out[..., 0] -= distance * torch.sin(th)
    out[..., 2] -= distance * torch.cos(th)
    return out
