"""``generate_house(house_id, seed)``: plan + types + walls/doors + furniture, deterministic per seed."""

from __future__ import annotations

import logging

import numpy as np
from scipy import ndimage

from etp_rl.sim.house.furnish import furnish_room
from etp_rl.sim.house.layout import (
    Door,
    House,
    HouseObject,
    Room,
    _assign_types,
    _cut_door,
    _plan,
    _wall_boxes,
    _wall_pieces,
)
from etp_rl.sim.house.occupancy import occupancy_grid

__all__ = ["CONNECT_RADIUS_M", "build_house", "generate_house"]

log = logging.getLogger(__name__)
CONNECT_RADIUS_M = 0.18  # every room must be reachable for the larger (RxR-CE) agent


def _doors(rng: np.random.Generator, rects: list, rooms: list[Room], pieces: list[list]) -> list[Door]:
    roles = [r[0] for r in rects]
    hall = roles.index("hall")
    living = roles.index("living")
    dining = roles.index("dining") if "dining" in roles else None
    doors: list[Door] = []

    def add(a: int, b: int, width: float | None, opening: bool) -> None:
        d = _cut_door(rng, pieces, a, b, width, opening)
        if d is not None:
            doors.append(d)

    for west in (living, dining):
        if west is not None:
            add(hall, west, None, True)
    if dining is not None:
        add(living, dining, rng.uniform(1.6, 2.6), True)
    for i, role in enumerate(roles):
        if role.startswith("front"):
            add(i, hall, rng.uniform(0.9, 1.05), False)
            if rooms[i].type == "kitchen":
                for west in (living, dining):
                    if west is not None:
                        add(i, west, rng.uniform(1.2, 1.8), True)
    for i, role in enumerate(roles):
        if role == "back":
            fronts = [p[4] if p[5] == i else p[5] for p in pieces if i in (p[4], p[5]) and
                      {p[4], p[5]} - {i, -1} and roles[p[4] if p[5] == i else p[5]].startswith("front")]
            # the front room sharing the longest wall with this back room
            best = max(fronts, key=lambda f: sum(p[3] - p[2] for p in pieces if {p[4], p[5]} == {i, f}))
            add(i, best, rng.uniform(0.85, 0.95), False)
    # a few extra doors between neighbouring front rooms (bedroom <-> bathroom, kitchen <-> dining room)
    for p in list(pieces):
        a, b = p[4], p[5]
        if a < 0 or b < 0 or not (roles[a].startswith("front") and roles[b].startswith("front")):
            continue
        pair = {rooms[a].type, rooms[b].type}
        if (pair in ({"bedroom", "bathroom"}, {"kitchen", "dining room"}) and rng.random() < 0.5) and \
                not any(set(d.rooms) == {a, b} for d in doors):
            add(a, b, rng.uniform(0.9, 1.0), False)
    return doors


def build_house(house_id: str, seed: int, n_rooms: int, room_len_m: tuple[float, float] = (2.7, 3.5),
                catalog: str = "default") -> House:
    """Build a house with exactly ``n_rooms`` rooms (4..13) from ``seed``; ``room_len_m``: see ``layout._plan``;
    ``catalog``: the furniture catalog (``catalog.FURNITURE_SETS``)."""
    rng = np.random.default_rng(seed)
    rects, W, D, _ = _plan(rng, n_rooms, room_len_m)
    types = _assign_types(rng, rects)
    rooms = [Room(i, t, tuple(float(v) for v in r)) for i, ((_, r), t) in enumerate(zip(rects, types))]
    pieces = _wall_pieces(rooms, W, D)
    doors = _doors(rng, rects, rooms, pieces)
    walls, lintels = _wall_boxes(pieces, doors)
    objects: list[HouseObject] = []
    for room in rooms:
        furnish_room(rng, room, doors, (W, D), objects, catalog)
    house = _assemble(house_id, seed, (W, D), rooms, doors, objects, walls, lintels)
    # reachability for the larger agent: drop free-standing objects until every room is one component
    for _ in range(len(objects)):
        bad = _unreachable_rooms(house)
        if not bad:
            break
        cands = [o for o in house.objects if o.obstacle and o.room in bad]
        if not cands:
            log.warning("house %s: rooms %s unreachable even without furniture", house_id, bad)
            break
        drop = cands[-1].index
        objects = [o for o in house.objects if o.index != drop]
        objects = [HouseObject(k, *[getattr(o, f) for f in ("category", "colour", "room", "box", "obstacle",
                                                             "rgb", "top_rgb")]) for k, o in enumerate(objects)]
        house = _assemble(house_id, seed, (W, D), rooms, doors, objects, walls, lintels)
    return house


def generate_house(house_id: str, seed: int, min_rooms: int = 4, max_rooms: int = 10,
                   room_len_m: tuple[float, float] = (2.7, 3.5), catalog: str = "default") -> House:
    """A house with a seeded number of rooms in ``[min_rooms, max_rooms]`` (4..13)."""
    if not 4 <= min_rooms <= max_rooms <= 13:
        raise ValueError(f"rooms per house must satisfy 4 <= min_rooms <= max_rooms <= 13, got {min_rooms}, {max_rooms}")
    lo, hi = (float(v) for v in room_len_m)
    if not 2.3 <= lo <= hi:
        raise ValueError(f"room_len_m must satisfy 2.3 <= lo <= hi, got {room_len_m}")
    n = int(np.random.default_rng([seed, 7]).integers(min_rooms, max_rooms + 1))
    return build_house(house_id, seed, n, (lo, hi), catalog)


def _assemble(house_id, seed, size, rooms, doors, objects, walls, lintels) -> House:
    obj_boxes = np.asarray([o.box for o in objects], np.float32).reshape(-1, 6)
    boxes = np.concatenate([walls, lintels, obj_boxes], axis=0)
    kind = np.concatenate([np.zeros(len(walls)), np.ones(len(lintels)), np.full(len(obj_boxes), 2)]).astype(np.int8)
    box_obj = np.concatenate([np.full(len(walls) + len(lintels), -1), np.arange(len(obj_boxes))]).astype(np.int32)
    obstacle = np.concatenate([np.ones(len(walls), bool), np.zeros(len(lintels), bool),
                               np.asarray([o.obstacle for o in objects], bool)])
    return House(house_id, seed, size, rooms, doors, objects, boxes, kind, box_obj, obstacle)


def _unreachable_rooms(house: House) -> set[int]:
    grid = occupancy_grid(house, 0.1)
    free = grid.free(CONNECT_RADIUS_M)
    lab, n = ndimage.label(free)
    if n == 0:
        return {r.index for r in house.rooms}
    sizes = ndimage.sum(free, lab, index=np.arange(1, n + 1))
    main = int(np.argmax(sizes)) + 1
    bad = set()
    for r in house.rooms:
        m = (grid.room == r.index) & free
        if not m.any() or not (lab[m] == main).any():
            bad.add(r.index)
    return bad
