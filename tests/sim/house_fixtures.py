"""Hand-built houses with known geometry for the house-world tests."""

from __future__ import annotations

import numpy as np

from etp_rl.sim.house.house_generator import _assemble
from etp_rl.sim.house.layout import Door, HouseObject, Room, _cut_door, _wall_boxes, _wall_pieces


def box_room(w: float = 6.0, d: float = 4.0, objects: tuple = ()) -> House:  # noqa: F821
    """One room [0,w] x [0,d]; wall inner faces at 0.05 and w-0.05 / d-0.05."""
    rooms = [Room(0, "living room", (0.0, 0.0, w, d))]
    pieces = _wall_pieces(rooms, w, d)
    walls, lintels = _wall_boxes(pieces, [])
    objs = [HouseObject(i, cat, "red", 0, box, True, (180, 40, 36), (200, 60, 50)) for i, (cat, box) in
            enumerate(objects)]
    return _assemble("test/box", 1, (w, d), rooms, [], objs, walls, lintels)


def two_rooms(door: bool = True) -> House:  # noqa: F821
    """Rooms [0,3]x[0,4] (kitchen) and [3,6]x[0,4] (bedroom), a 1 m door in x = 3 centred at z = 1 if ``door``."""
    rooms = [Room(0, "kitchen", (0.0, 0.0, 3.0, 4.0)), Room(1, "bedroom", (3.0, 0.0, 6.0, 4.0))]
    pieces = _wall_pieces(rooms, 6.0, 4.0)
    doors: list[Door] = []
    if door:
        p = next(q for q in pieces if {q[4], q[5]} == {0, 1})
        pieces.remove(p)
        pieces += [[p[0], p[1], p[2], 0.5, p[4], p[5]], [p[0], p[1], 1.5, p[3], p[4], p[5]]]
        doors.append(Door((0, 1), (3.0, 1.0), 1.0, "x", False))
    walls, lintels = _wall_boxes(pieces, doors)
    return _assemble("test/two", 2, (6.0, 4.0), rooms, doors, [], walls, lintels)


__all__ = ["_cut_door", "box_room", "np", "two_rooms"]
