"""The simulator contract (docs/architecture.md §3): batched over B agents, knows nothing of graphs or language.

Coordinates are Habitat-style world coordinates: y up, yaw counter-clockwise about +y, yaw 0 faces -z,
forward vector ``(-sin yaw, 0, -cos yaw)`` (docs/conventions.md §0).

Low-level action ids follow Habitat: 0 STOP, 1 MOVE_FORWARD, 2 TURN_LEFT, 3 TURN_RIGHT.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import torch

__all__ = ["Simulator", "SimSettings", "STOP", "MOVE_FORWARD", "TURN_LEFT", "TURN_RIGHT", "NUM_VIEWS",
           "partial_reset_args"]

STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2, 3
NUM_VIEWS = 12  # panorama views at headings 0, 30, ..., 330 deg counter-clockwise; view 0 = agent heading


@dataclass(frozen=True)
class SimSettings:
    """Agent and sensor settings; defaults are R2R-CE's (docs/conventions.md §3)."""

    forward_step_m: float = 0.25
    turn_angle_deg: float = 15.0  # 30 for RxR-CE settings
    agent_radius_m: float = 0.10  # 0.18 for RxR-CE settings
    allow_sliding: bool = True  # False for RxR-CE evaluation (stop on collision)
    sensor_height_m: float = 1.25
    hfov_deg: float = 90.0
    image_size: int = 64  # square RGB-D views; small by default for CPU
    depth_min_m: float = 0.0
    depth_max_m: float = 10.0


class Simulator(abc.ABC):
    """Batched simulator over B agents; each agent may be in a different scene.

    Tensors: positions ``[K, 3]`` float32, yaws ``[K]`` float32 radians, ``idx`` a ``[K]`` long tensor of agent
    slots (K <= B).
    """

    settings: SimSettings
    batch_size: int

    @abc.abstractmethod
    def reset(self, scene_ids: list[str], positions: torch.Tensor, yaws: torch.Tensor) -> None:
        """Place all B agents: ``scene_ids`` [B], ``positions`` [B,3], ``yaws`` [B]."""

    @abc.abstractmethod
    def teleport(self, idx: torch.Tensor, positions: torch.Tensor, yaws: torch.Tensor) -> None:
        """Move agents ``idx`` to ``positions`` [K,3] / ``yaws`` [K] without collision checks (same scene)."""

    @abc.abstractmethod
    def step(self, idx: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Apply low-level ``actions`` [K] to agents ``idx``; returns ``collided`` [K] bool."""

    @abc.abstractmethod
    def panorama(self, idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """12-view panorama of agents ``idx``: RGB [K,12,3,H,W] uint8 and z-depth [K,12,1,H,W] float metres."""

    @abc.abstractmethod
    def geodesic_distance(self, idx: torch.Tensor, points: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """Geodesic distance [K, P] from ``points`` [K,P,3] to ``goal`` [K,3] in each agent's scene; inf if unreachable."""

    @abc.abstractmethod
    def shortest_path(self, idx: int, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        """Shortest path [P,3] from ``a`` [3] to ``b`` [3] in agent ``idx``'s scene (empty [0,3] if unreachable)."""

    @property
    @abc.abstractmethod
    def positions(self) -> torch.Tensor:
        """Current positions [B,3]."""

    @property
    @abc.abstractmethod
    def yaws(self) -> torch.Tensor:
        """Current yaws [B]."""


def partial_reset_args(batch_size: int, idx, scene_ids, positions, yaws
                       ) -> tuple[torch.Tensor, list[str], torch.Tensor, torch.Tensor]:
    """Checked ``reset_agents`` arguments: agent ids [K] (long, each in [0, B)), K scene ids, positions [K,3] and
    yaws [K] (float32); ``IndexError`` / ``ValueError`` naming what is wrong."""
    idx = torch.as_tensor(idx).reshape(-1).long()
    if idx.numel() and (int(idx.min()) < 0 or int(idx.max()) >= batch_size):
        raise IndexError(f"agent ids must be in [0, {batch_size}), got {idx.tolist()}")
    scene_ids = list(scene_ids)
    positions = torch.as_tensor(positions, dtype=torch.float32).reshape(-1, 3)
    yaws = torch.as_tensor(yaws, dtype=torch.float32).reshape(-1)
    if not (len(scene_ids) == positions.shape[0] == yaws.shape[0] == idx.shape[0]):
        raise ValueError(f"reset_agents: {idx.shape[0]} agents need as many scene ids, positions and yaws; got "
                         f"{len(scene_ids)}, {positions.shape[0]}, {yaws.shape[0]}")
    return idx, scene_ids, positions, yaws
