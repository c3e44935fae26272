"""Seeded procedural floor plans: typed rectangular rooms off a hallway, walls with doors, furniture.

A house is a rectangle ``x in [0, W], z in [0, D]`` (Habitat frame, y up, floor at y = 0). The plan is the
common "hallway spine": a living room (optionally split into living + dining) spans the west end, a hallway
runs east from it, and a strip of rooms lies on each side of the hallway; deep strip rooms may be split into
a front room and a back room reached through it (en-suite bathrooms, closets). Walls are 0.1 m thick
vertical boxes of height 2.5 m, doors are gaps with a lintel above, open-plan openings have no lintel.
Everything is a list of axis-aligned boxes ``(x0, y0, z0, x1, y1, z1)`` so the renderer, the collision
test and the occupancy grid share one geometry. ``generate_house(seed)`` is deterministic.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from etp_rl.sim.house.catalog import WALL_HEIGHT_M

__all__ = ["LINTEL_Y0_M", "WALL_HALF_THICKNESS_M", "Door", "House", "HouseObject", "Room"]

log = logging.getLogger(__name__)

WALL_HALF_THICKNESS_M = 0.05
LINTEL_Y0_M = 2.05
_Q = 0.05  # plan coordinates are multiples of 5 cm


@dataclass(frozen=True)
class Room:
    """A rectangular room ``rect = (x0, z0, x1, z1)``; ``type`` is a ``catalog.ROOM_TYPES`` name."""

    index: int
    type: str
    rect: tuple[float, float, float, float]

    @property
    def centre(self) -> tuple[float, float]:
        return (0.5 * (self.rect[0] + self.rect[2]), 0.5 * (self.rect[1] + self.rect[3]))

    @property
    def area(self) -> float:
        return (self.rect[2] - self.rect[0]) * (self.rect[3] - self.rect[1])


@dataclass(frozen=True)
class Door:
    """A gap in the wall between ``rooms`` (room indices; -1 = outside) centred at ``centre`` (x, z).

    ``axis`` is the wall line: ``"x"`` for a wall on the line x = const (the door is crossed along x), ``"z"``
    for a wall on z = const. ``is_opening``: a wide open-plan opening without a lintel.
    """

    rooms: tuple[int, int]
    centre: tuple[float, float]
    width: float
    axis: str
    is_opening: bool


@dataclass(frozen=True)
class HouseObject:
    """A piece of furniture or decoration: ``box = (x0, y0, z0, x1, y1, z1)``, a named colour and its RGB."""

    index: int
    category: str
    colour: str
    room: int
    box: tuple[float, float, float, float, float, float]
    obstacle: bool
    rgb: tuple[int, int, int]
    top_rgb: tuple[int, int, int]

    @property
    def centre(self) -> tuple[float, float]:
        return (0.5 * (self.box[0] + self.box[3]), 0.5 * (self.box[2] + self.box[5]))


@dataclass
class House:
    """One procedural house: rooms, doors, objects and the box geometry shared by render/collision/maps.

    Box arrays (S boxes): ``boxes`` [S,6] float32 ``(x0,y0,z0,x1,y1,z1)``; ``box_kind`` [S] int8 (0 wall,
    1 lintel, 2 object); ``box_object`` [S] int32 object index or -1; ``box_obstacle`` [S] bool (blocks an
    agent of height 1.5 m).
    """

    house_id: str
    seed: int
    size: tuple[float, float]
    rooms: list[Room]
    doors: list[Door]
    objects: list[HouseObject]
    boxes: np.ndarray = field(repr=False)
    box_kind: np.ndarray = field(repr=False)
    box_object: np.ndarray = field(repr=False)
    box_obstacle: np.ndarray = field(repr=False)

    def room_at(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Room index of world points (any shape); -1 outside every room (walls count as the nearest side)."""
        x = np.asarray(x, dtype=np.float64)
        z = np.asarray(z, dtype=np.float64)
        out = np.full(np.broadcast(x, z).shape, -1, dtype=np.int64)
        for r in self.rooms:
            x0, z0, x1, z1 = r.rect
            out[(x >= x0) & (x < x1) & (z >= z0) & (z < z1)] = r.index
        return out

    @property
    def num_rooms(self) -> int:
        return len(self.rooms)


def _q(v: float) -> float:
    return round(float(round(v / _Q) * _Q), 2)


# ----------------------------------------------------------------------------------------------- plan rects
def _split_length(rng: np.random.Generator, length: float, k: int, min_w: float) -> list[float]:
    """Cut ``length`` into ``k`` pieces each >= ``min_w`` (quantised); returns the k+1 cut positions from 0."""
    spare = length - k * min_w
    w = rng.dirichlet(np.full(k, 2.0)) * spare + min_w
    cuts = [0.0]
    for wi in w[:-1]:
        cuts.append(_q(cuts[-1] + wi))
    cuts.append(length)
    return cuts


def _plan(rng: np.random.Generator, n_rooms: int, room_len_m: tuple[float, float] = (2.7, 3.5)
          ) -> tuple[list[tuple[str, tuple]], float, float, dict]:
    """Room rectangles with a role tag ("living", "dining", "hall", "front_n", "front_s", "back"), W, D, links.

    ``room_len_m``: the range of the mean room length along the hallway (the hallway is ``k`` times that).
    """
    n_rest = n_rooms - 2
    dining = n_rooms >= 6 and rng.random() < 0.5
    n_rest -= int(dining)
    deep = max(0, n_rest - 6) + int(n_rest >= 4 and rng.random() < 0.35)
    deep = min(deep, n_rest - 2, 2)
    kn = int(np.ceil((n_rest - deep) / 2))
    ks = n_rest - deep - kn
    # which strips carry a deep split: first the north, then the south
    deep_n = min(deep, kn)
    deep_s = deep - deep_n
    dn = rng.uniform(4.6, 5.4) if deep_n else rng.uniform(3.0, 4.2)
    ds = rng.uniform(4.6, 5.4) if deep_s else rng.uniform(3.0, 4.2)
    hw = rng.uniform(1.25, 1.7)
    xl = rng.uniform(3.8, 5.4)
    k = max(kn, ks, 1)
    L = _q(k * rng.uniform(*room_len_m))
    dn, ds, hw, xl = _q(dn), _q(ds), _q(hw), _q(xl)
    W, D = round(_q(xl + L), 2), round(_q(dn + hw + ds), 2)
    rects: list[tuple[str, tuple]] = []
    if dining:
        zc = _q(rng.uniform(0.45, 0.6) * D)
        rects.append(("living", (0.0, 0.0, xl, zc)))
        rects.append(("dining", (0.0, zc, xl, D)))
    else:
        rects.append(("living", (0.0, 0.0, xl, D)))
    rects.append(("hall", (xl, dn, W, dn + hw)))
    for side, kk, z0, z1, dp in (("n", kn, 0.0, dn, deep_n), ("s", ks, dn + hw, D, deep_s)):
        if kk == 0:
            continue
        cuts = _split_length(rng, L, kk, 2.3)
        order = rng.permutation(np.arange(1, kk))[:dp] if kk > 1 else np.array([0])[:dp]
        for j in range(kk):
            x0, x1 = _q(xl + cuts[j]), _q(xl + cuts[j + 1])
            if j in set(order.tolist()):
                # split along z: the front part touches the hallway, the back part is behind it
                cut = _q(rng.uniform(1.9, (z1 - z0) - 2.4))
                if side == "n":  # hallway at z1
                    rects.append(("back", (x0, z0, x1, z0 + cut)))
                    rects.append((f"front_{side}", (x0, z0 + cut, x1, z1)))
                else:
                    rects.append(("back", (x0, z1 - cut, x1, z1)))
                    rects.append((f"front_{side}", (x0, z0, x1, z1 - cut)))
            else:
                rects.append((f"front_{side}", (x0, z0, x1, z1)))
    return rects, W, D, {"xl": xl, "dn": dn, "hw": hw}


_TYPICAL_AREA = {"bedroom": 12.0, "dining room": 11.0, "office": 9.0, "bathroom": 5.0, "laundry room": 4.5,
                 "closet": 3.0}


def _assign_types(rng: np.random.Generator, rects: list[tuple[str, tuple]]) -> list[str]:
    """Room types for the plan: living/dining/hallway by role, a kitchen next to the living room, then by size."""
    types = [""] * len(rects)
    area = [(r[2] - r[0]) * (r[3] - r[1]) for _, r in rects]
    kitchen = None
    for i, (role, r) in enumerate(rects):
        if role == "living":
            types[i] = "living room"
        elif role == "dining":
            types[i] = "dining room"
        elif role == "hall":
            types[i] = "hallway"
    # kitchen: a front room touching the living/dining wall x = xl (the westmost front room), north or south
    fronts = [i for i, (role, _) in enumerate(rects) if role.startswith("front")]
    if fronts:
        west = min(r[0] for _, r in (rects[i] for i in fronts))
        cands = [i for i in fronts if abs(rects[i][1][0] - west) < 1e-6]
        kitchen = int(cands[rng.integers(len(cands))])
        types[kitchen] = "kitchen"
    backs = [i for i, (role, _) in enumerate(rects) if role == "back"]
    for i in backs:
        types[i] = "bathroom" if rng.random() < 0.6 else "closet"
    rest = [i for i in fronts if i != kitchen]
    pool = ["bedroom", "bathroom"] + list(rng.permutation(["bedroom", "office", "laundry room", "bedroom", "bathroom"]))
    pool += list(rng.permutation(["bedroom", "office", "bathroom", "bedroom"]))  # big houses: look-alike rooms
    if "dining room" not in types:
        pool.insert(2, "dining room")
    chosen = pool[: len(rest)]
    chosen.sort(key=lambda t: -_TYPICAL_AREA[t] + rng.normal(0, 1.5))
    rest.sort(key=lambda i: -area[i])
    for i, t in zip(rest, chosen):
        types[i] = str(t)
    return types


# ----------------------------------------------------------------------------------------------- walls
def _wall_pieces(rooms: list[Room], W: float, D: float) -> list[list]:
    """Wall pieces ``[axis, c, a0, a1, room_lo, room_hi]`` on the boundaries between different rooms.

    ``axis "x"``: the line x = c spanning z in [a0, a1], room_lo on the -x side; ``"z"``: z = c over x.
    """
    house = House("tmp", 0, (W, D), rooms, [], [], np.zeros((0, 6)), np.zeros(0), np.zeros(0), np.zeros(0))
    xs = sorted({v for r in rooms for v in (r.rect[0], r.rect[2])})
    zs = sorted({v for r in rooms for v in (r.rect[1], r.rect[3])})
    eps = 1e-3
    pieces: list[list] = []
    for axis, lines, breaks in (("x", xs, zs), ("z", zs, xs)):
        for c in lines:
            for a0, a1 in zip(breaks[:-1], breaks[1:]):
                m = 0.5 * (a0 + a1)
                if axis == "x":
                    lo, hi = house.room_at(c - eps, m), house.room_at(c + eps, m)
                else:
                    lo, hi = house.room_at(m, c - eps), house.room_at(m, c + eps)
                lo, hi = int(lo), int(hi)
                if lo == hi:
                    continue
                if pieces and pieces[-1][:2] == [axis, c] and pieces[-1][3] == a0 and pieces[-1][4:] == [lo, hi]:
                    pieces[-1][3] = a1
                else:
                    pieces.append([axis, c, a0, a1, lo, hi])
    return pieces


def _cut_door(rng: np.random.Generator, pieces: list[list], a: int, b: int, width: float | None,
              opening: bool) -> Door | None:
    """Cut a door between rooms ``a`` and ``b`` in their longest shared wall piece; ``width None`` = whole piece."""
    cands = [p for p in pieces if {p[4], p[5]} == {a, b}]
    if not cands:
        return None
    p = max(cands, key=lambda q: q[3] - q[2])
    length = p[3] - p[2]
    if width is None:
        width = length - 0.1
    width = min(width, length - 0.3)
    if width < 0.8:
        return None
    margin = 0.15 + width / 2
    u = _q(rng.uniform(p[2] + margin, p[3] - margin)) if p[3] - margin > p[2] + margin else 0.5 * (p[2] + p[3])
    u = float(np.clip(u, p[2] + width / 2, p[3] - width / 2))
    pieces.remove(p)
    for s0, s1 in ((p[2], u - width / 2), (u + width / 2, p[3])):
        if s1 - s0 > 0.02:
            pieces.append([p[0], p[1], s0, s1, p[4], p[5]])
    centre = (p[1], u) if p[0] == "x" else (u, p[1])
    return Door((a, b), centre, float(width), p[0], opening)


def _wall_boxes(pieces: list[list], doors: list[Door]) -> tuple[np.ndarray, np.ndarray]:
    """Wall boxes [Nw,6] (full height) and lintel boxes [Nl,6] above the non-opening doors."""
    t = WALL_HALF_THICKNESS_M
    walls = []
    for axis, c, a0, a1, _, _ in pieces:
        if axis == "x":
            walls.append((c - t, 0.0, a0 - t, c + t, WALL_HEIGHT_M, a1 + t))
        else:
            walls.append((a0 - t, 0.0, c - t, a1 + t, WALL_HEIGHT_M, c + t))
    lintels = []
    for d in doors:
        if d.is_opening:
            continue
        h = d.width / 2
        if d.axis == "x":
            lintels.append((d.centre[0] - t, LINTEL_Y0_M, d.centre[1] - h, d.centre[0] + t, WALL_HEIGHT_M, d.centre[1] + h))
        else:
            lintels.append((d.centre[0] - h, LINTEL_Y0_M, d.centre[1] - t, d.centre[0] + h, WALL_HEIGHT_M, d.centre[1] + t))
    return np.asarray(walls, np.float32).reshape(-1, 6), np.asarray(lintels, np.float32).reshape(-1, 6)
