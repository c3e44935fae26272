"""``HouseSim``: the embedded procedural house world behind the ``Simulator`` contract (docs/architecture.md §3.1)."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import torch

from etp_rl.sim.base import (MOVE_FORWARD, NUM_VIEWS, TURN_LEFT, TURN_RIGHT, SimSettings, Simulator,
                            partial_reset_args)
from etp_rl.sim.house.geodesic import GeodesicGrid, batched_distance
from etp_rl.sim.house.layout import House
from etp_rl.sim.house.motion import step_motion, turned_yaw
from etp_rl.sim.house.occupancy import OccupancyGrid, clearance_np, obstacle_rects, occupancy_grid
from etp_rl.sim.house.render import render_panorama
from etp_rl.sim.house.render_numba import render_panorama_numba
from etp_rl.sim.house.scene import SceneBatch, SceneTensors, restack_scenes, scene_tensors
from etp_rl.sim.house.world import World, load_world, parse_scene_id

__all__ = ["HEATMAP_ANGLES", "HEATMAP_DISTANCES", "RENDERERS", "HouseAssets", "HouseSim"]

log = logging.getLogger(__name__)

HEATMAP_ANGLES = 120  # 3-degree bins, clockwise from the agent heading
HEATMAP_DISTANCES = 12  # (k + 1) * 0.25 m
_HEATMAP_STEP_M = 0.05
# panorama renderers, same signature and (checked: tests/sim/test_render_numba.py) the same images
RENDERERS = {"numba": render_panorama_numba, "torch": render_panorama}


@dataclass
class HouseAssets:
    """Everything derived from one house: geometry, occupancy grid, render tensors, geodesics per radius."""

    house: House
    grid: OccupancyGrid
    tensors: SceneTensors
    rects: np.ndarray
    geodesics: dict[float, GeodesicGrid]

    def geodesic(self, radius: float) -> GeodesicGrid:
        r = round(float(radius), 4)
        if r not in self.geodesics:
            self.geodesics[r] = GeodesicGrid(self.grid, r)
        return self.geodesics[r]


class HouseSim(Simulator):
    """Batched simulator over B agents in procedural houses.

    Args:
        world: a world name under ``envs/`` (``"house_default"``) or a folder with a ``manifest.json``.
        batch_size: number of agent slots B.
        settings: agent/sensor settings (R2R-CE defaults; RxR-CE: ``turn_angle_deg=30, agent_radius_m=0.18,
            allow_sliding=False``).
        renderer: ``"numba"`` (the fused kernel, ``render_numba``, default) or ``"torch"`` (eager torch,
            ``render``); both give the same images, numba ~8x faster on CPU.

    Scene ids are ``"<world>/<house>"`` (``"house_default/h0042"``); ``world.scene_ids(split)`` lists them.

    Examples:
        >>> sim = HouseSim("house_default", batch_size=2)
        >>> sid = sim.world.scene_ids("train")[0]
        >>> p = sim.sample_navigable_points(sid, 2, seed=0)
        >>> sim.reset([sid, sid], p, torch.zeros(2))
        >>> rgb, depth = sim.panorama(torch.arange(2))
        >>> rgb.shape, depth.shape
        (torch.Size([2, 12, 3, 64, 64]), torch.Size([2, 12, 1, 64, 64]))
    """

    def __init__(self, world: str = "house_default", batch_size: int = 1, settings: SimSettings | None = None,
                 renderer: str = "numba") -> None:
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        if renderer not in RENDERERS:
            raise ValueError(f"HouseSim renderer={renderer!r}; choose one of {sorted(RENDERERS)}")
        self.renderer = renderer
        self._render = RENDERERS[renderer]
        self.settings = settings or SimSettings()
        self.batch_size = int(batch_size)
        self.world: World = load_world(world)
        self._assets: dict[str, HouseAssets] = {}
        self._scene_ids: list[str] | None = None
        self._batch: SceneBatch | None = None
        self._pos = torch.zeros(batch_size, 3)
        self._yaw = torch.zeros(batch_size)
        self.collision_count = torch.zeros(batch_size, dtype=torch.long)
        self._slot_geo: list[GeodesicGrid | None] = [None] * batch_size

    # ------------------------------------------------------------------ assets
    def assets(self, scene_id: str) -> HouseAssets:
        """The (cached) house, occupancy grid and render tensors of ``scene_id``."""
        w, h = parse_scene_id(scene_id)
        if w != self.world.name:
            raise ValueError(f"scene {scene_id!r} is not in this simulator's world {self.world.name!r}")
        if scene_id not in self._assets:
            house = self.world.house(h)
            grid = occupancy_grid(house, self.world.grid_cell_m)
            self._assets[scene_id] = HouseAssets(house, grid, scene_tensors(house, grid), obstacle_rects(house), {})
        return self._assets[scene_id]

    def house(self, idx: int) -> House:
        """The house agent ``idx`` is in."""
        return self.assets(self.scene_ids[idx]).house

    @property
    def scene_ids(self) -> list[str]:
        if self._scene_ids is None:
            raise RuntimeError("HouseSim.reset(scene_ids, positions, yaws) must be called first")
        return list(self._scene_ids)

    # ------------------------------------------------------------------ contract
    def reset(self, scene_ids: list[str], positions: torch.Tensor, yaws: torch.Tensor) -> None:
        scene_ids = list(scene_ids)
        positions = torch.as_tensor(positions, dtype=torch.float32)
        yaws = torch.as_tensor(yaws, dtype=torch.float32)
        if len(scene_ids) != self.batch_size or positions.shape != (self.batch_size, 3) or \
                yaws.shape != (self.batch_size,):
            raise ValueError(f"reset needs {self.batch_size} scene ids, positions [{self.batch_size},3] and yaws "
                             f"[{self.batch_size}]; got {len(scene_ids)}, {tuple(positions.shape)}, {tuple(yaws.shape)}")
        if self._scene_ids is None:
            self._scene_ids = [""] * self.batch_size
        self.reset_agents(torch.arange(self.batch_size), scene_ids, positions, yaws)

    def reset_agents(self, idx: torch.Tensor, scene_ids: list[str], positions: torch.Tensor,
                     yaws: torch.Tensor) -> None:
        """Partial reset: place agents ``idx`` [K] in ``scene_ids`` [K] at ``positions`` [K,3] / ``yaws`` [K],
        zeroing only their collision counters (the others keep their scene, pose and counter).

        Starts are checked: a position outside the free space of its scene raises ``ValueError``.
        """
        if self._scene_ids is None:
            raise RuntimeError("HouseSim.reset(scene_ids, positions, yaws) must place all agents first")
        idx, scene_ids, positions, yaws = partial_reset_args(self.batch_size, idx, scene_ids, positions, yaws)
        for b, sid, p in zip(idx.tolist(), scene_ids, positions):
            self._check_free(sid, p, f"reset: agent {b}")
        new = list(self._scene_ids)
        for b, sid in zip(idx.tolist(), scene_ids):
            new[b] = sid
            self._slot_geo[b] = None
        if self._batch is None or new != self._scene_ids:
            self._batch = restack_scenes(self._batch, [self.assets(s).tensors for s in new], rasters_in_place=True)
        self._scene_ids = new
        self._pos[idx] = positions
        self._yaw[idx] = torch.remainder(yaws, 2 * math.pi)
        self.collision_count[idx] = 0

    def teleport(self, idx: torch.Tensor, positions: torch.Tensor, yaws: torch.Tensor) -> None:
        idx = self._idx(idx)
        self._pos[idx] = torch.as_tensor(positions, dtype=torch.float32).reshape(-1, 3)
        self._yaw[idx] = torch.remainder(torch.as_tensor(yaws, dtype=torch.float32).reshape(-1), 2 * math.pi)

    def step(self, idx: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        idx = self._idx(idx)
        actions = torch.as_tensor(actions).reshape(-1).long()
        if actions.shape[0] != idx.shape[0]:
            raise ValueError(f"step: {idx.shape[0]} agent ids but {actions.shape[0]} actions")
        bad = (actions < 0) | (actions > 3)
        if bool(bad.any()):
            raise ValueError(f"step: action ids must be 0 STOP, 1 FORWARD, 2 LEFT, 3 RIGHT; got "
                             f"{actions[bad].tolist()} for agents {idx[bad].tolist()}")
        s = self.settings
        fi = idx[actions == MOVE_FORWARD]  # obstacles only for the agents that move
        pos, yaw, collided = step_motion(self._batch.obstacles[fi], self._batch.obstacle_valid[fi], self._pos[idx],
                                         self._yaw[idx], actions, forward_step_m=s.forward_step_m,
                                         turn_angle_deg=s.turn_angle_deg, radius=s.agent_radius_m,
                                         allow_sliding=s.allow_sliding)
        self._pos[idx], self._yaw[idx] = pos, yaw
        self.collision_count[idx] += collided.long()
        return collided

    def turn_steps(self, idx: torch.Tensor, counts: torch.Tensor, actions: torch.Tensor) -> None:
        """Turn agents ``idx`` [K] ``counts`` [K] times by ``actions`` [K] (TURN_LEFT / TURN_RIGHT): the same yaws
        as ``counts.max()`` calls of ``step(idx[counts > t], actions[counts > t])`` (turns never collide, so the
        collision counters stay), without their per-call overhead. Used by ``nav.controller`` when present."""
        idx = self._idx(idx)
        counts = torch.as_tensor(counts).reshape(-1).long()
        actions = torch.as_tensor(actions).reshape(-1).long()
        if not (counts.shape[0] == actions.shape[0] == idx.shape[0]):
            raise ValueError(f"turn_steps: {idx.shape[0]} agent ids, {counts.shape[0]} counts, {actions.shape[0]} "
                             f"actions")
        bad = ((actions != TURN_LEFT) & (actions != TURN_RIGHT) & (counts > 0)) | (counts < 0)
        if bool(bad.any()):
            raise ValueError(f"turn_steps: needs TURN_LEFT (2) / TURN_RIGHT (3) and counts >= 0; got actions "
                             f"{actions[bad].tolist()}, counts {counts[bad].tolist()} for agents {idx[bad].tolist()}")
        yaw = self._yaw[idx]
        for t in range(int(counts.max()) if counts.numel() else 0):
            a = counts > t  # step_motion's own turn (elementwise, so the same bits)
            yaw[a] = turned_yaw(yaw[a], actions[a], self.settings.turn_angle_deg)
        self._yaw[idx] = yaw

    def panorama(self, idx: torch.Tensor, timings: dict[str, float] | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        idx = self._idx(idx)
        s = self.settings
        return self._render(self._batch.index(idx), self._pos[idx], self._yaw[idx], width=s.image_size,
                            hfov_deg=s.hfov_deg, sensor_height_m=s.sensor_height_m, depth_min_m=s.depth_min_m,
                            depth_max_m=s.depth_max_m, num_views=NUM_VIEWS, timings=timings)

    def geodesic_distance(self, idx: torch.Tensor, points: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """Geodesic distances [K,P] from ``points`` [K,P,3] to ``goal`` [K,3] (inf unreachable), all agents at once
        (``geodesic.batched_distance``; the same values as one ``GeodesicGrid.distance`` per agent)."""
        idx = self._idx(idx)
        points = torch.as_tensor(points, dtype=torch.float32).reshape(idx.shape[0], -1, 3)
        goal = torch.as_tensor(goal, dtype=torch.float32).reshape(idx.shape[0], 3)
        geos = [self._slot_geodesic(b) for b in idx.tolist()]
        d = batched_distance(geos, points[..., [0, 2]].numpy(), goal[:, [0, 2]].numpy())
        return torch.from_numpy(d).float()

    def _slot_geodesic(self, b: int) -> GeodesicGrid:
        """The agent-radius ``GeodesicGrid`` of agent ``b``'s house (cached per slot until its scene changes)."""
        g = self._slot_geo[b]
        if g is None:
            g = self._slot_geo[b] = self.assets(self._scene_ids[b]).geodesic(self.settings.agent_radius_m)
        return g

    def shortest_path(self, idx: int, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        geo = self.assets(self.scene_ids[int(idx)]).geodesic(self.settings.agent_radius_m)
        a = torch.as_tensor(a, dtype=torch.float32).reshape(3)
        b = torch.as_tensor(b, dtype=torch.float32).reshape(3)
        xz = geo.shortest_path(a[[0, 2]].numpy(), b[[0, 2]].numpy())
        out = torch.zeros(len(xz), 3)
        out[:, 0], out[:, 2] = torch.from_numpy(xz[:, 0]).float(), torch.from_numpy(xz[:, 1]).float()
        out[:, 1] = a[1]
        return out

    @property
    def positions(self) -> torch.Tensor:
        return self._pos.clone()

    @property
    def yaws(self) -> torch.Tensor:
        return self._yaw.clone()

    # ------------------------------------------------------------------ extras
    def navigable_heatmap(self, idx: torch.Tensor) -> torch.Tensor:
        """Straight-line navigability [K,120,12] bool around agents ``idx``.

        Angle bin a is ``3a`` degrees CLOCKWISE from the agent heading; distance bin k is ``(k+1) * 0.25`` m;
        True if moving straight that far in that direction keeps the agent radius clear of obstacles.
        """
        idx = self._idx(idx)
        K = idx.shape[0]
        ang = self._yaw[idx][:, None] - torch.arange(HEATMAP_ANGLES, dtype=torch.float32) * math.radians(3.0)
        n = int(round(HEATMAP_DISTANCES * 0.25 / _HEATMAP_STEP_M))
        r = torch.arange(1, n + 1, dtype=torch.float32) * _HEATMAP_STEP_M  # [n]
        fx, fz = -torch.sin(ang), -torch.cos(ang)  # [K,A]
        px = self._pos[idx, 0][:, None, None] + fx[..., None] * r
        pz = self._pos[idx, 2][:, None, None] + fz[..., None] * r
        from etp_rl.sim.house.occupancy import clearance_torch

        clr = clearance_torch(self._batch.obstacles[idx], self._batch.obstacle_valid[idx], px.reshape(K, -1),
                              pz.reshape(K, -1)).reshape(K, HEATMAP_ANGLES, n)
        ok = torch.cumprod((clr >= self.settings.agent_radius_m - 1e-6).to(torch.int32), dim=-1).bool()
        per = n // HEATMAP_DISTANCES
        return ok[..., per - 1::per]

    def free_space_mask(self, scene_id: str, radius: float | None = None) -> tuple[np.ndarray, OccupancyGrid]:
        """Free cells [nx,nz] bool of ``scene_id`` for ``radius`` (default: the agent's), with the grid."""
        a = self.assets(scene_id)
        return a.grid.free(self.settings.agent_radius_m if radius is None else radius), a.grid

    def clearance(self, scene_id: str, points: np.ndarray) -> np.ndarray:
        """Exact clearance [N] (metres to the nearest obstacle footprint) of world points [N,3]; 0 outside."""
        a = self.assets(scene_id)
        p = np.asarray(points, np.float64).reshape(-1, 3)
        c = clearance_np(a.rects, p[:, 0], p[:, 2])
        c[a.house.room_at(p[:, 0], p[:, 2]) < 0] = 0.0
        return c

    def is_navigable(self, scene_id: str, points: np.ndarray) -> np.ndarray:
        """Whether world points [N,3] are free for the agent radius and reachable (in the main component)."""
        p = np.asarray(points, np.float64).reshape(-1, 3)
        ok = self.clearance(scene_id, p) >= self.settings.agent_radius_m - 1e-6
        return ok & self._main_component(scene_id)[self.assets(scene_id).geodesic(self.settings.agent_radius_m)
                                                 .cell_index(p[:, [0, 2]])]

    def _main_component(self, scene_id: str) -> np.ndarray:
        from scipy import ndimage

        geo = self.assets(scene_id).geodesic(self.settings.agent_radius_m)
        if not hasattr(geo, "_main"):
            lab, n = ndimage.label(geo.free)
            sizes = ndimage.sum(geo.free, lab, index=np.arange(1, n + 1))
            geo._main = (lab == int(np.argmax(sizes)) + 1).reshape(-1)
        return geo._main

    def sample_navigable_points(self, scene_id: str, n: int, seed: int | np.random.Generator = 0) -> torch.Tensor:
        """``n`` random navigable floor points [n,3] of ``scene_id`` (cell centres of the main component)."""
        rng = np.random.default_rng(seed)
        a = self.assets(scene_id)
        cells = np.nonzero(self._main_component(scene_id))[0]
        pick = cells[rng.integers(len(cells), size=n)]
        i, j = np.divmod(pick, a.grid.shape[1])
        x, z = a.grid.centre_of(i, j)
        pts = np.stack([x, np.zeros_like(x), z], 1)
        return torch.from_numpy(pts).float()

    # ------------------------------------------------------------------ helpers
    def _idx(self, idx) -> torch.Tensor:
        if self._batch is None:
            raise RuntimeError("HouseSim.reset(scene_ids, positions, yaws) must be called first")
        idx = torch.as_tensor(idx).reshape(-1).long()
        if idx.numel() and (int(idx.min()) < 0 or int(idx.max()) >= self.batch_size):
            raise IndexError(f"agent ids must be in [0, {self.batch_size}), got {idx.tolist()}")
        return idx

    def _check_free(self, scene_id: str, p: torch.Tensor, what: str) -> None:
        c = float(self.clearance(scene_id, p.reshape(1, 3).numpy())[0])
        if c < self.settings.agent_radius_m - 1e-6:
            raise ValueError(f"{what}: start {p.tolist()} in {scene_id} is outside free space (clearance {c:.3f} m "
                             f"< agent radius {self.settings.agent_radius_m} m)")
