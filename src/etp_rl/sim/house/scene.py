"""Torch tensors of houses for the batched renderer and collision test, stacked and padded over agents."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from etp_rl.sim.house.catalog import ROOM_TYPES
from etp_rl.sim.house.layout import House
from etp_rl.sim.house.occupancy import OccupancyGrid, obstacle_rects
from etp_rl.sim.house.textures import FLOOR_TEXEL_M, bake_floor, pack_rgb

__all__ = ["SceneBatch", "SceneTensors", "restack_scenes", "scene_tensors", "stack_scenes"]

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
    _split: dict | None = field(default=None, init=False, repr=False, compare=False)
    """Cache of ``_split_of``: the wall / other sections of the box fields (``restack_scenes``)."""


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
    room_grid [U,NX,NZ], floor [U,FX,FZ] packed; ``scene_row`` [K] says which one each row uses.
    ``sources`` are the K ``SceneTensors`` a stacked batch was built from (empty for ``index`` sub-batches)."""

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
    sources: tuple = ()

    def index(self, idx: torch.Tensor) -> SceneBatch:
        """The sub-batch of rows ``idx`` [K] (the per-house rasters are shared, not copied)."""
        shared = ("room_grid", "floor")
        return SceneBatch(*(getattr(self, f)[idx] if isinstance(getattr(self, f), torch.Tensor) and f not in shared
                            else () if f == "sources" else getattr(self, f) for f in self.__dataclass_fields__))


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
        n_wall_slots=nw, sources=tuple(scenes),
    )


# box fields of SceneBatch split into walls / other boxes, with their padding fill
_BOX_FIELDS = {"boxes": _FAR, "kind": -1, "obj": -1, "rgb": 0, "top": 0}


def _split_of(s: SceneTensors) -> dict:
    """The wall / other sections of ``s``'s box fields (cached on ``s``; as ``stack_scenes`` gathers them)."""
    if s._split is None:
        w, o = _sections(s)
        s._split = {f: (getattr(s, f)[w], getattr(s, f)[o]) for f in _BOX_FIELDS}
        s._split["n"] = (int(w.numel()), int(o.numel()))
    return s._split


def _unique(scenes) -> list:
    """Distinct scenes in order of first appearance (``stack_scenes``' raster order)."""
    seen: dict[int, SceneTensors] = {}
    for s in scenes:
        seen.setdefault(id(s), s)
    return list(seen.values())


def restack_scenes(prev: SceneBatch | None, scenes: list[SceneTensors], *, rasters_in_place: bool = False
                   ) -> SceneBatch:
    """``stack_scenes(scenes)``, equal to it tensor for tensor, reusing what ``prev`` (a ``stack_scenes`` or
    ``restack_scenes`` result) already holds: when the padded sizes are unchanged only the rows whose scene
    changed are rewritten (into a copy: ``prev`` itself is not modified), and the per-house rasters are shared
    as they are when the distinct houses (in first-appearance order) and raster sizes are the same.
    ``rasters_in_place``: when only some distinct houses changed (same count and raster sizes), rewrite just
    their raster rows in ``prev``'s raster tensors (so ``prev`` and its ``index`` sub-batches change: only for
    an owner that drops ``prev``, like ``HouseSim``).

    Why: ``HouseSim.reset_agents`` restacks the whole batch whenever one agent changes house (~17 ms at B=32,
    mostly the 30 MB of rasters); this makes the common partial reset cost the changed rows only.
    """
    K = len(scenes)
    if prev is None or len(prev.sources) != K or not K:
        return stack_scenes(scenes)
    cells = {s.grid_cell for s in scenes}
    if len(cells) != 1:
        raise ValueError(f"all scenes of a batch must share one grid cell size, got {sorted(cells)}")
    splits = [_split_of(s) for s in scenes]
    nw = max(sp["n"][0] for sp in splits)
    no = max(sp["n"][1] for sp in splits)
    nob = max(s.obstacles.shape[0] for s in scenes)
    nr = max(s.room_type.shape[0] for s in scenes)
    same_pad = (prev.n_wall_slots == nw and prev.boxes.shape[1] == nw + no and prev.obstacles.shape[1] == nob
                and prev.room_type.shape[1] == nr)
    if not same_pad:
        return stack_scenes(scenes)
    rows = [k for k, (a, b) in enumerate(zip(prev.sources, scenes)) if a is not b]
    out = {f: getattr(prev, f).clone() for f in (*_BOX_FIELDS, "box_valid", "obstacles", "obstacle_valid",
                                                 "room_type", "grid_origin", "floor_origin")}
    for k in rows:
        s, sp = scenes[k], splits[k]
        a, b = sp["n"]
        for f, fill in _BOX_FIELDS.items():
            t = out[f][k]
            t.fill_(fill)
            t[:a] = sp[f][0]
            t[nw:nw + b] = sp[f][1]
        v = out["box_valid"][k]
        v.fill_(False)
        v[:a] = True
        v[nw:nw + b] = True
        out["obstacles"][k].fill_(_FAR)
        out["obstacles"][k, :s.obstacles.shape[0]] = s.obstacles
        out["obstacle_valid"][k].fill_(False)
        out["obstacle_valid"][k, :s.obstacles.shape[0]] = True
        out["room_type"][k].fill_(0)
        out["room_type"][k, :s.room_type.shape[0]] = s.room_type
        out["grid_origin"][k] = torch.tensor(s.grid_origin, dtype=torch.float32)
        out["floor_origin"][k] = torch.tensor(s.floor_origin, dtype=torch.float32)
    us = _unique(scenes)
    uid = {id(s): u for u, s in enumerate(us)}
    shape_g = (len(us), max(s.room_grid.shape[0] for s in us), max(s.room_grid.shape[1] for s in us))
    shape_f = (len(us), max(s.floor.shape[0] for s in us), max(s.floor.shape[1] for s in us))
    prev_us = _unique(prev.sources)
    same_shape = tuple(prev.room_grid.shape) == shape_g and tuple(prev.floor.shape) == shape_f  # also same U
    if same_shape and all(a is b for a, b in zip(prev_us, us)):
        grid, floor = prev.room_grid, prev.floor
    elif same_shape and rasters_in_place:
        grid, floor = prev.room_grid, prev.floor
        for u, (a, b) in enumerate(zip(prev_us, us)):
            if a is not b:
                _raster_row(grid, u, b.room_grid)
                _raster_row(floor, u, b.floor)
    else:
        grid, floor = _rasters(us, "room_grid", shape_g, torch.long), _rasters(us, "floor", shape_f, torch.int32)
    return SceneBatch(
        scene_row=torch.tensor([uid[id(s)] for s in scenes], dtype=torch.long),
        boxes=out["boxes"], box_valid=out["box_valid"], kind=out["kind"], obj=out["obj"], rgb=out["rgb"],
        top=out["top"], obstacles=out["obstacles"], obstacle_valid=out["obstacle_valid"], room_grid=grid,
        grid_origin=out["grid_origin"], grid_cell=float(scenes[0].grid_cell), room_type=out["room_type"],
        floor=floor, floor_origin=out["floor_origin"], floor_texel=FLOOR_TEXEL_M, n_wall_slots=nw,
        sources=tuple(scenes),
    )


def _rasters(us: list[SceneTensors], f: str, shape: tuple[int, int, int], dtype: torch.dtype) -> torch.Tensor:
    """The zero-padded stack [U,NX,NZ] of raster ``f`` of ``us`` (written once: rows, then their zero margins)."""
    out = torch.empty(shape, dtype=dtype)
    for u, s in enumerate(us):
        _raster_row(out, u, getattr(s, f))
    return out


def _raster_row(out: torch.Tensor, u: int, r: torch.Tensor) -> None:
    """Write raster ``r`` [a,b] into row ``u`` of ``out`` [U,NX,NZ], zeroing the rest of the row."""
    a, b = r.shape
    out[u, :a, :b] = r
    out[u, a:] = 0
    out[u, :a, b:] = 0
