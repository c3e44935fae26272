"""Torch tensors of houses for the batched renderer and collision test, stacked and padded over agents."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from etp_rl.sim.house.catalog import ROOM_TYPES
from etp_rl.sim.house.layout import House
from etp_rl.sim.house.occupancy import OccupancyGrid, obstacle_rects
from etp_rl.sim.house.textures import FLOOR_TEXEL_M, bake_floor, pack_rgb

__all__ = ["SceneBatch", "SceneTensors", "scene_tensors", "stack_scenes"]

_FAR = 1.0e6


@dataclass
class SceneTensors:
    """One house as tensors. Room rows are ``room index + 1`` (row 0 = outside).

    boxes [S,6] (x0,y0,z0,x1,y1,z1); kind [S] long (0 wall, 1 lintel, 2 object); obj [S] long; rgb/top [S]
    int32 packed colours; obstacles [N,4] footprints; room_grid [nx,nz] long (room + 1); room_type [R+1] long
    (``catalog.ROOM_TYPES`` index); floor [fx,fz] int32 packed floor texture with origin ``floor_origin``.
    """

    boxes: torch.Tensor
    kind: torch.Tensor
    obj: torch.Tensor
    rgb: torch.Tensor
    top: torch.Tensor
    obstacles: torch.Tensor
    room_grid: torch.Tensor
    grid_origin: tuple[float, float]
    grid_cell: float
    room_type: torch.Tensor
    floor: torch.Tensor
    floor_origin: tuple[float, float]


def scene_tensors(house: House, grid: OccupancyGrid) -> SceneTensors:
    """Convert ``house`` (and its occupancy grid's room map) to tensors."""
    S = house.boxes.shape[0]
    rgb = np.zeros((S, 3), np.float32)
    top = np.zeros((S, 3), np.float32)  # walls: unused (the wall table gives their colour)
    for s in range(S):
        o = int(house.box_object[s])
        if o >= 0:
            rgb[s] = house.objects[o].rgb
            top[s] = house.objects[o].top_rgb
        else:
            rgb[s] = top[s] = (200, 196, 188) if house.box_kind[s] == 1 else (0, 0, 0)
    room_type = [0] + [ROOM_TYPES.index(r.type) for r in house.rooms]
    floor, floor_origin = bake_floor(house, FLOOR_TEXEL_M)
    return SceneTensors(
        boxes=torch.from_numpy(house.boxes.astype(np.float32)),
        kind=torch.from_numpy(house.box_kind.astype(np.int64)),
        obj=torch.from_numpy(house.box_object.astype(np.int64)),
        rgb=torch.from_numpy(pack_rgb(rgb)),
        top=torch.from_numpy(pack_rgb(top)),
        obstacles=torch.from_numpy(obstacle_rects(house)),
        room_grid=torch.from_numpy(grid.room.astype(np.int64) + 1),
        grid_origin=grid.origin,
        grid_cell=grid.cell_m,
        room_type=torch.tensor(room_type, dtype=torch.long),
        floor=torch.from_numpy(floor),
        floor_origin=floor_origin,
    )


@dataclass
class SceneBatch:
    """K scenes padded to common sizes: boxes [K,S,6], box_valid [K,S], kind/obj [K,S], rgb/top [K,S] packed,
    obstacles [K,N,4] + obstacle_valid [K,N], grid_origin [K,2], grid_cell float, room_type [K,R],
    floor_origin [K,2], floor_texel float; box slots ``[:n_wall_slots]`` are walls (or padding), the rest
    lintels and objects (or padding). The rasters are stored once per distinct house (U of them):
    room_grid [U,NX,NZ], floor [U,FX,FZ] packed; ``scene_row`` [K] says which one each row uses."""

    scene_row: torch.Tensor
    boxes: torch.Tensor
    box_valid: torch.Tensor
    kind: torch.Tensor
    obj: torch.Tensor
    rgb: torch.Tensor
    top: torch.Tensor
    obstacles: torch.Tensor
    obstacle_valid: torch.Tensor
    room_grid: torch.Tensor
    grid_origin: torch.Tensor
    grid_cell: float
    room_type: torch.Tensor
    floor: torch.Tensor
    floor_origin: torch.Tensor
    floor_texel: float
    n_wall_slots: int

    def index(self, idx: torch.Tensor) -> SceneBatch:
        """The sub-batch of rows ``idx`` [K] (the per-house rasters are shared, not copied)."""
        shared = ("room_grid", "floor")
        return SceneBatch(*(getattr(self, f)[idx] if isinstance(getattr(self, f), torch.Tensor) and f not in shared
                            else getattr(self, f) for f in self.__dataclass_fields__))


def _pad(ts: list[torch.Tensor], fill: float) -> torch.Tensor:
    n = max(t.shape[0] for t in ts)
    out = torch.full((len(ts), n, *ts[0].shape[1:]), fill, dtype=ts[0].dtype)
    for k, t in enumerate(ts):
        out[k, : t.shape[0]] = t
    return out


def _sections(st: SceneTensors) -> tuple[torch.Tensor, torch.Tensor]:
    wall = st.kind == 0
    return torch.nonzero(wall).squeeze(1), torch.nonzero(~wall).squeeze(1)


def stack_scenes(scenes: list[SceneTensors]) -> SceneBatch:
    """Stack ``scenes`` (one per agent, repeats allowed) into a padded ``SceneBatch``.

    Boxes are reordered per scene: the walls first (``n_wall_slots`` padded slots), then lintels and objects,
    so the renderer can test the two sections separately. ``obj`` keeps each box's object index.
    """
    cells = {s.grid_cell for s in scenes}
    if len(cells) != 1:
        raise ValueError(f"all scenes of a batch must share one grid cell size, got {sorted(cells)}")
    secs = [_sections(s) for s in scenes]
    nw = max(int(w.numel()) for w, _ in secs)

    def two(field: str, fill) -> torch.Tensor:
        a = _pad([getattr(s, field)[w] for s, (w, _) in zip(scenes, secs)], fill)
        b = _pad([getattr(s, field)[o] for s, (_, o) in zip(scenes, secs)], fill)
        return torch.cat([a, b], dim=1)

    boxes = two("boxes", _FAR)
    valid = torch.cat([_pad([torch.ones(w.numel(), dtype=torch.bool) for w, _ in secs], False),
                       _pad([torch.ones(o.numel(), dtype=torch.bool) for _, o in secs], False)], dim=1)
    obst = _pad([s.obstacles for s in scenes], _FAR)
    ovalid = _pad([torch.ones(s.obstacles.shape[0], dtype=torch.bool) for s in scenes], False)
    # per-house rasters are stored once per distinct house; ``scene_row`` maps agents to them
    uniq: dict[int, int] = {}
    for s in scenes:
        uniq.setdefault(id(s), len(uniq))
    first = {v: s for s in scenes for k, v in [(id(s), uniq[id(s)])]}
    us = [first[u] for u in range(len(uniq))]
    nx = max(s.room_grid.shape[0] for s in us)
    nz = max(s.room_grid.shape[1] for s in us)
    grid = torch.zeros((len(us), nx, nz), dtype=torch.long)
    fx = max(s.floor.shape[0] for s in us)
    fz = max(s.floor.shape[1] for s in us)
    floor = torch.zeros((len(us), fx, fz), dtype=torch.int32)
    for u, s in enumerate(us):
        grid[u, : s.room_grid.shape[0], : s.room_grid.shape[1]] = s.room_grid
        floor[u, : s.floor.shape[0], : s.floor.shape[1]] = s.floor
    return SceneBatch(
        scene_row=torch.tensor([uniq[id(s)] for s in scenes], dtype=torch.long),
        boxes=boxes, box_valid=valid, kind=two("kind", -1), obj=two("obj", -1), rgb=two("rgb", 0),
        top=two("top", 0), obstacles=obst, obstacle_valid=ovalid, room_grid=grid,
        grid_origin=torch.tensor([s.grid_origin for s in scenes], dtype=torch.float32),
        grid_cell=float(scenes[0].grid_cell), room_type=_pad([s.room_type for s in scenes], 0), floor=floor,
        floor_origin=torch.tensor([s.floor_origin for s in scenes], dtype=torch.float32), floor_texel=FLOOR_TEXEL_M,
        n_wall_slots=nw,
    )
