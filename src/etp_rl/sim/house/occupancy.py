"""Free space: exact clearance to obstacle footprints, and the occupancy grid inflated by the agent radius.

The agent is a vertical cylinder; an obstacle is any box that starts below the agent's height (walls,
furniture; not rugs, paintings or lintels). Clearance of a floor point = Euclidean distance to the nearest
obstacle footprint (an axis-aligned rectangle), so inflation by a radius has rounded corners, like a navmesh.
The same function decides collisions (``motion``), grid free space (``geodesic``) and valid starts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from etp_rl.sim.house.layout import House

__all__ = ["OccupancyGrid", "clearance_np", "clearance_torch", "obstacle_rects", "occupancy_grid"]


def obstacle_rects(house: House) -> np.ndarray:
    """Obstacle footprints [N,4] ``(x0, z0, x1, z1)`` float32 (walls and obstacle objects)."""
    b = house.boxes[house.box_obstacle]
    return np.ascontiguousarray(b[:, [0, 2, 3, 5]], dtype=np.float32)


def clearance_np(rects: np.ndarray, x: np.ndarray, z: np.ndarray, chunk: int = 65536) -> np.ndarray:
    """Distance from points ``x, z`` [N] to the nearest rectangle in ``rects`` [S,4] (0 inside one)."""
    x = np.asarray(x, np.float32).ravel()
    z = np.asarray(z, np.float32).ravel()
    out = np.empty(x.shape[0], np.float32)
    cx = 0.5 * (rects[:, 0] + rects[:, 2])
    cz = 0.5 * (rects[:, 1] + rects[:, 3])
    hx = 0.5 * (rects[:, 2] - rects[:, 0])
    hz = 0.5 * (rects[:, 3] - rects[:, 1])
    for s in range(0, x.shape[0], chunk):
        dx = np.maximum(np.abs(x[s:s + chunk, None] - cx) - hx, 0.0)
        dz = np.maximum(np.abs(z[s:s + chunk, None] - cz) - hz, 0.0)
        out[s:s + chunk] = np.sqrt((dx * dx + dz * dz).min(axis=1)) if rects.shape[0] else np.inf
    return out


def clearance_torch(rects: torch.Tensor, valid: torch.Tensor, x: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
    """Batched clearance: ``rects`` [K,S,4], ``valid`` [K,S] bool, points ``x, z`` [K,P] -> [K,P]."""
    cx = 0.5 * (rects[..., 0] + rects[..., 2])
    cz = 0.5 * (rects[..., 1] + rects[..., 3])
    hx = 0.5 * (rects[..., 2] - rects[..., 0])
    hz = 0.5 * (rects[..., 3] - rects[..., 1])
    dx = (x[..., None] - cx[:, None]).abs_().sub_(hx[:, None]).clamp_(min=0.0)
    dz = (z[..., None] - cz[:, None]).abs_().sub_(hz[:, None]).clamp_(min=0.0)
    d2 = dx * dx + dz * dz
    d2 = d2.masked_fill(~valid[:, None], float("inf"))
    return d2.amin(dim=-1).sqrt()


@dataclass
class OccupancyGrid:
    """A cell grid over the house: cell (i, j) has centre ``(origin_x + (i + .5) c, origin_z + (j + .5) c)``.

    ``clearance`` [nx, nz] float32 metres to the nearest obstacle (0 outside the house); ``room`` [nx, nz] int
    room index (-1 outside).
    """

    cell_m: float
    origin: tuple[float, float]
    clearance: np.ndarray
    room: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.clearance.shape

    def free(self, radius: float) -> np.ndarray:
        """Free cells [nx, nz] bool for an agent of ``radius`` metres."""
        return self.clearance >= radius

    def cell_of(self, x: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cell indices of world points (clipped to the grid)."""
        i = np.floor((np.asarray(x) - self.origin[0]) / self.cell_m).astype(np.int64)
        j = np.floor((np.asarray(z) - self.origin[1]) / self.cell_m).astype(np.int64)
        return np.clip(i, 0, self.shape[0] - 1), np.clip(j, 0, self.shape[1] - 1)

    def centre_of(self, i: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World x, z of cell centres."""
        return (self.origin[0] + (np.asarray(i) + 0.5) * self.cell_m,
                self.origin[1] + (np.asarray(j) + 0.5) * self.cell_m)


def occupancy_grid(house: House, cell_m: float = 0.1) -> OccupancyGrid:
    """Exact-clearance occupancy grid of ``house`` with ``cell_m`` cells and a one-cell margin outside."""
    W, D = house.size
    ox, oz = -cell_m, -cell_m
    nx, nz = int(np.ceil((W + 2 * cell_m) / cell_m)), int(np.ceil((D + 2 * cell_m) / cell_m))
    xs = ox + (np.arange(nx) + 0.5) * cell_m
    zs = oz + (np.arange(nz) + 0.5) * cell_m
    X, Z = np.meshgrid(xs, zs, indexing="ij")
    clr = clearance_np(obstacle_rects(house), X, Z).reshape(nx, nz)
    room = house.room_at(X, Z).reshape(nx, nz)
    clr[room < 0] = 0.0
    return OccupancyGrid(cell_m, (ox, oz), clr.astype(np.float32), room.astype(np.int16))
