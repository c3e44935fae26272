"""Room-dependent furniture placement: categories, sizes and colours from a
``catalog.FURNITURE_SETS`` catalog.

Objects go against walls, into corners, on the floor (rugs), on walls (paintings, mirrors, windows on
exterior walls only) or free-standing, by rejection sampling: no overlaps, and a clear zone in front of each
door so every room stays reachable (``generator`` checks reachability afterwards and drops objects if not).
"""

from __future__ import annotations

import numpy as np

from etp_rl.sim.house.catalog import COLOURS, FURNITURE_SETS, FurnitureSpec
from etp_rl.sim.house.layout import WALL_HALF_THICKNESS_M, Door, HouseObject, Room

__all__ = ["MIRROR_RGB", "WINDOW_RGB", "furnish_room"]

WINDOW_RGB = (176, 206, 236)
MIRROR_RGB = (190, 200, 208)
_T = WALL_HALF_THICKNESS_M + 0.01
_DOOR_DEPTH = 1.1
_MAX_TRIES = 40

Box = tuple[float, float, float, float, float, float]


def _overlap2d(a: Box, b: Box, gap: float) -> bool:
    return a[0] < b[3] + gap and b[0] < a[3] + gap and a[2] < b[5] + gap and b[2] < a[5] + gap


def _overlap3d(a: Box, b: Box, gap: float) -> bool:
    return _overlap2d(a, b, gap) and a[1] < b[4] and b[1] < a[4]


def _door_zones(room: Room, doors: list[Door]) -> list[Box]:
    zones = []
    for d in doors:
        if room.index not in d.rooms:
            continue
        h = d.width / 2 + 0.25
        cx, cz = d.centre
        if d.axis == "x":
            zones.append((cx - _DOOR_DEPTH, 0.0, cz - h, cx + _DOOR_DEPTH, 3.0, cz + h))
        else:
            zones.append((cx - h, 0.0, cz - _DOOR_DEPTH, cx + h, 3.0, cz + _DOOR_DEPTH))
    return zones


def _sides(room: Room, size: tuple[float, float]) -> list[tuple[str, float, bool]]:
    """The room's four walls: (side, length, is_exterior)."""
    x0, z0, x1, z1 = room.rect
    W, D = size
    return [("N", x1 - x0, z0 <= 1e-6), ("S", x1 - x0, z1 >= D - 1e-6),
            ("W", z1 - z0, x0 <= 1e-6), ("E", z1 - z0, x1 >= W - 1e-6)]


def _against(room: Room, side: str, u: float, w: float, d: float, y0: float, h: float) -> Box:
    """Box of width ``w`` (along the wall, starting at fraction-free offset ``u``) and depth ``d`` on ``side``."""
    x0, z0, x1, z1 = room.rect
    if side == "N":
        return (x0 + u, y0, z0 + _T, x0 + u + w, y0 + h, z0 + _T + d)
    if side == "S":
        return (x0 + u, y0, z1 - _T - d, x0 + u + w, y0 + h, z1 - _T)
    if side == "W":
        return (x0 + _T, y0, z0 + u, x0 + _T + d, y0 + h, z0 + u + w)
    return (x1 - _T - d, y0, z0 + u, x1 - _T, y0 + h, z0 + u + w)


def _candidate(rng: np.random.Generator, spec: FurnitureSpec, room: Room, size: tuple[float, float],
               placed: list[HouseObject]) -> list[Box]:
    """One or more candidate boxes for ``spec`` in ``room`` (a list: chairs come as a set)."""
    w, d, h = (rng.uniform(a, b) for a, b in zip(spec.size_min, spec.size_max))
    x0, z0, x1, z1 = room.rect
    rw, rd = x1 - x0, z1 - z0
    sides = _sides(room, size)
    if spec.placement in ("wall", "mounted"):
        if spec.category == "window":
            sides = [s for s in sides if s[2]]
            if not sides:
                return []
        lengths = np.array([s[1] for s in sides])
        side, length, _ = sides[rng.choice(len(sides), p=lengths / lengths.sum())]
        if w > length - 2 * _T - 0.1:
            return []
        u = rng.uniform(_T + 0.02, length - _T - 0.02 - w)
        return [_against(room, side, u, w, d, spec.y0, h)]
    if spec.placement == "corner":
        cx, cz = rng.integers(2), rng.integers(2)
        bx0 = x0 + _T + 0.02 if cx == 0 else x1 - _T - 0.02 - w
        bz0 = z0 + _T + 0.02 if cz == 0 else z1 - _T - 0.02 - d
        return [(bx0, 0.0, bz0, bx0 + w, h, bz0 + d)]
    if spec.placement in ("centre", "floor"):
        if (rw < rd) != (w < d):
            w, d = d, w
        if w > rw - 1.6 or d > rd - 1.6:
            if spec.placement == "centre" or w > rw - 0.6 or d > rd - 0.6:
                return []
        cx = rng.uniform(x0 + 0.4 * rw, x1 - 0.4 * rw)
        cz = rng.uniform(z0 + 0.4 * rd, z1 - 0.4 * rd)
        return [(cx - w / 2, 0.0, cz - d / 2, cx + w / 2, h, cz + d / 2)]
    if spec.placement == "chairs":
        tables = [o for o in placed if o.category == spec.around and o.room == room.index]
        if not tables:
            return []
        t = tables[-1].box
        along_x = (t[3] - t[0]) >= (t[5] - t[2])
        n = int(rng.integers(spec.count[0], spec.count[1] + 1))
        one_side = spec.around != "dining table"  # stools: all along one side of the kitchen island
        side0 = int(rng.integers(2)) if one_side else 0
        out = []
        for k in range(n):
            side = side0 if one_side else k % 2
            slot = (k + 1) / (n + 1) if one_side else (k // 2 + 1) / (n // 2 + n % 2 + 1)
            if along_x:
                cx = t[0] + slot * (t[3] - t[0])
                cz = t[2] - 0.05 - d / 2 if side == 0 else t[5] + 0.05 + d / 2
            else:
                cz = t[2] + slot * (t[5] - t[2])
                cx = t[0] - 0.05 - w / 2 if side == 0 else t[3] + 0.05 + w / 2
            out.append((cx - w / 2, 0.0, cz - d / 2, cx + w / 2, h, cz + d / 2))
        return out
    raise ValueError(f"unknown furniture placement {spec.placement!r} for {spec.category!r}")


def _fits(box: Box, spec: FurnitureSpec, room: Room, placed: list[HouseObject], zones: list[Box],
          skip_cat: str | None = None) -> bool:
    x0, z0, x1, z1 = room.rect
    if box[0] < x0 + _T - 1e-6 or box[3] > x1 - _T + 1e-6 or box[2] < z0 + _T - 1e-6 or box[5] > z1 - _T + 1e-6:
        return False
    is_rug = spec.placement == "floor"
    if not is_rug and any(_overlap2d(box, z, 0.0) for z in zones):
        return False
    for o in placed:
        if o.room != room.index or o.category == skip_cat:
            continue
        o_rug = o.box[4] < 0.05
        if is_rug != o_rug:
            continue
        if spec.placement == "mounted" or o.box[1] > 0.5:
            if _overlap3d(box, o.box, 0.05):
                return False
        elif _overlap2d(box, o.box, 0.05):
            return False
    return True


def _rgb(rng: np.random.Generator, name: str, category: str) -> tuple[int, int, int]:
    if category == "window":
        return WINDOW_RGB
    if category == "mirror":
        return MIRROR_RGB
    base = np.asarray(COLOURS[name], dtype=np.float64)
    return tuple(int(v) for v in np.clip(base + rng.integers(-12, 13, size=3), 0, 255))


def furnish_room(rng: np.random.Generator, room: Room, doors: list[Door], size: tuple[float, float],
                 placed: list[HouseObject], catalog: str = "default") -> None:
    """Append this room's objects to ``placed`` (object indices continue ``len(placed)``); ``catalog``: a
    ``catalog.FURNITURE_SETS`` name."""
    if catalog not in FURNITURE_SETS:
        raise ValueError(f"unknown furniture catalog {catalog!r}; catalogs: {sorted(FURNITURE_SETS)}")
    zones = _door_zones(room, doors)
    for spec in FURNITURE_SETS[catalog][room.type]:
        n = int(rng.integers(spec.count[0], spec.count[1] + 1)) if rng.random() < spec.prob else 0
        if spec.placement == "chairs":
            n = 1 if n else 0  # the chair set is one candidate
        for _ in range(n):
            for _try in range(_MAX_TRIES):
                boxes = _candidate(rng, spec, room, size, placed)
                if boxes and all(_fits(b, spec, room, placed, zones, skip_cat=spec.around
                                       if spec.placement == "chairs" else None) for b in boxes):
                    colour = str(spec.colours[rng.integers(len(spec.colours))])
                    rgb = _rgb(rng, colour, spec.category)
                    top = COLOURS[spec.top_colour] if spec.top_colour else tuple(min(255, int(c * 1.1)) for c in rgb)
                    for b in boxes:
                        placed.append(HouseObject(len(placed), spec.category, colour, room.index,
                                                  tuple(float(v) for v in b), spec.obstacle, rgb, tuple(top)))
                    break
