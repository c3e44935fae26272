"""What a house is made of: room types, their materials, and the furniture each room type holds.

The place and object words follow the R2R train counts of ``docs/data.md`` ("What R2R
instructions talk about"): hallways, bedrooms, bathrooms, kitchens, dining and living rooms, closets,
offices and laundries; doors, tables, beds, chairs, couches, sinks, fireplaces, rugs, counters, desks,
paintings, mirrors, windows, plants and pianos. Colours are named so that a speaker can say them.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "CATEGORIES",
    "COLOURS",
    "FURNITURE",
    "FURNITURE_R2R",
    "FURNITURE_SETS",
    "ROOM_STYLES",
    "ROOM_TYPES",
    "WALL_HEIGHT_M",
    "FurnitureSpec",
    "RoomStyle",
]

WALL_HEIGHT_M = 2.5

# Index = room type id (0 is reserved for "outside").
ROOM_TYPES: tuple[str, ...] = (
    "outside",
    "hallway",
    "living room",
    "dining room",
    "kitchen",
    "bedroom",
    "bathroom",
    "office",
    "laundry room",
    "closet",
)

# Named colours (RGB 0-255) a speaker can say.
COLOURS: dict[str, tuple[int, int, int]] = {
    "white": (232, 232, 228),
    "black": (38, 38, 40),
    "grey": (128, 128, 132),
    "brown": (112, 72, 40),
    "beige": (214, 196, 160),
    "red": (178, 40, 36),
    "blue": (44, 76, 168),
    "green": (52, 128, 60),
    "yellow": (222, 186, 52),
    "orange": (214, 116, 40),
    "pink": (222, 150, 170),
    "purple": (110, 60, 140),
}


@dataclass(frozen=True)
class RoomStyle:
    """Materials of one room type: wall/floor base colours and texture kinds.

    ``floor_texture``: 0 planks (wood), 1 tiles, 2 carpet (noise), 3 stone slabs.
    ``wall_texture``: 0 plain paint, 1 tiles (wet rooms), 2 wallpaper stripes, 3 wainscoting (lower panel).
    """

    wall_rgb: tuple[int, int, int]
    floor_rgb: tuple[int, int, int]
    floor_texture: int
    wall_texture: int
    ceiling_rgb: tuple[int, int, int] = (236, 236, 232)


ROOM_STYLES: dict[str, RoomStyle] = {
    "outside": RoomStyle((90, 90, 90), (90, 90, 90), 3, 0),
    "hallway": RoomStyle((206, 200, 186), (150, 104, 62), 0, 3),
    "living room": RoomStyle((222, 208, 178), (166, 118, 72), 0, 0),
    "dining room": RoomStyle((190, 150, 120), (138, 92, 56), 0, 3),
    "kitchen": RoomStyle((236, 236, 230), (176, 176, 170), 1, 1),
    "bedroom": RoomStyle((168, 186, 214), (150, 132, 120), 2, 2),
    "bathroom": RoomStyle((200, 226, 232), (226, 226, 226), 1, 1),
    "office": RoomStyle((178, 196, 168), (122, 96, 76), 2, 0),
    "laundry room": RoomStyle((226, 226, 214), (140, 150, 160), 3, 1),
    "closet": RoomStyle((210, 200, 190), (160, 140, 120), 2, 0),
}


@dataclass(frozen=True)
class FurnitureSpec:
    """One kind of object a room may hold.

    Sizes are (width along the wall, depth from the wall, height) ranges in metres; ``placement`` is
    ``"wall"`` (back against a wall), ``"centre"`` (free-standing), ``"mounted"`` (thin, on a wall, from
    ``y0`` up: paintings, mirrors, windows), ``"floor"`` (flat on the floor: rugs) or ``"corner"``.
    ``obstacle`` False: the agent can pass (rugs) or it sits inside the wall's inflation (mounted).
    """

    category: str
    size_min: tuple[float, float, float]
    size_max: tuple[float, float, float]
    placement: str
    colours: tuple[str, ...]
    count: tuple[int, int] = (1, 1)
    prob: float = 1.0
    y0: float = 0.0
    obstacle: bool = True
    top_colour: str | None = None  # e.g. a bed's linen; None = same as the sides
    around: str = "dining table"  # placement "chairs": the category the set stands around


_WOOD = ("brown", "black", "white", "beige")
_SOFT = ("red", "blue", "green", "grey", "beige", "brown", "yellow", "orange", "purple", "pink")

_COMMON_DECOR = (
    FurnitureSpec("painting", (0.6, 0.04, 0.5), (1.2, 0.05, 0.9), "mounted", _SOFT, (0, 2), 0.8, y0=1.2,
                  obstacle=False),
    FurnitureSpec("plant", (0.35, 0.35, 0.6), (0.6, 0.6, 1.4), "corner", ("green",), (0, 1), 0.5),
)

FURNITURE: dict[str, tuple[FurnitureSpec, ...]] = {
    "hallway": (
        FurnitureSpec("table", (0.8, 0.35, 0.75), (1.2, 0.45, 0.85), "wall", _WOOD, (0, 1), 0.5),
        FurnitureSpec("mirror", (0.5, 0.04, 0.8), (0.8, 0.05, 1.2), "mounted", ("grey",), (0, 1), 0.5, y0=0.9,
                      obstacle=False),
        FurnitureSpec("rug", (1.0, 0.7, 0.02), (2.4, 1.0, 0.02), "floor", ("red", "blue", "beige", "green"), (0, 1),
                      0.6, obstacle=False),
        *_COMMON_DECOR,
    ),
    "living room": (
        FurnitureSpec("couch", (1.8, 0.85, 0.8), (2.4, 1.0, 0.9), "wall", _SOFT, (1, 2)),
        FurnitureSpec("coffee table", (0.9, 0.5, 0.4), (1.3, 0.7, 0.45), "centre", _WOOD, (0, 1), 0.8),
        FurnitureSpec("tv", (1.0, 0.35, 1.1), (1.6, 0.45, 1.4), "wall", ("black",), (0, 1), 0.8),
        FurnitureSpec("fireplace", (1.2, 0.45, 1.1), (1.8, 0.6, 1.3), "wall", ("white", "grey", "red"), (0, 1), 0.5),
        FurnitureSpec("piano", (1.4, 0.6, 1.2), (1.6, 0.7, 1.3), "wall", ("black", "brown"), (0, 1), 0.3),
        FurnitureSpec("armchair", (0.8, 0.8, 0.85), (1.0, 0.9, 0.95), "corner", _SOFT, (0, 2), 0.7),
        FurnitureSpec("bookshelf", (0.8, 0.35, 1.8), (1.4, 0.4, 2.1), "wall", _WOOD, (0, 1), 0.6),
        FurnitureSpec("rug", (1.6, 1.2, 0.02), (2.6, 1.8, 0.02), "floor", ("red", "blue", "beige", "grey"), (0, 1), 0.7,
                      obstacle=False),
        FurnitureSpec("window", (1.0, 0.04, 1.0), (1.8, 0.05, 1.2), "mounted", ("white",), (0, 2), 0.8, y0=0.9,
                      obstacle=False),
        *_COMMON_DECOR,
    ),
    "dining room": (
        FurnitureSpec("dining table", (1.4, 0.9, 0.75), (2.0, 1.1, 0.78), "centre", _WOOD, (1, 1)),
        FurnitureSpec("chair", (0.45, 0.45, 0.95), (0.5, 0.5, 1.0), "chairs", _WOOD, (2, 4)),
        FurnitureSpec("cabinet", (1.0, 0.45, 0.9), (1.6, 0.5, 1.1), "wall", _WOOD, (0, 1), 0.6),
        FurnitureSpec("window", (1.0, 0.04, 1.0), (1.6, 0.05, 1.2), "mounted", ("white",), (0, 1), 0.7, y0=0.9,
                      obstacle=False),
        *_COMMON_DECOR,
    ),
    "kitchen": (
        FurnitureSpec("counter", (1.6, 0.6, 0.9), (3.0, 0.65, 0.92), "wall", ("white", "grey", "beige", "black"),
                      (1, 2), top_colour="grey"),
        FurnitureSpec("fridge", (0.7, 0.7, 1.8), (0.9, 0.75, 1.9), "wall", ("white", "grey", "black"), (1, 1)),
        FurnitureSpec("stove", (0.6, 0.6, 0.9), (0.8, 0.65, 0.92), "wall", ("black", "white", "grey"), (1, 1),
                      top_colour="black"),
        FurnitureSpec("sink", (0.6, 0.55, 0.9), (0.9, 0.6, 0.92), "wall", ("white", "grey"), (0, 1), 0.8),
        FurnitureSpec("table", (0.9, 0.8, 0.75), (1.3, 0.9, 0.78), "centre", _WOOD, (0, 1), 0.5),
        FurnitureSpec("window", (0.8, 0.04, 0.8), (1.2, 0.05, 1.0), "mounted", ("white",), (0, 1), 0.6, y0=1.1,
                      obstacle=False),
    ),
    "bedroom": (
        FurnitureSpec("bed", (1.4, 1.9, 0.55), (1.8, 2.1, 0.65), "wall", _WOOD + ("blue", "grey"), (1, 1),
                      top_colour="white"),
        FurnitureSpec("nightstand", (0.45, 0.4, 0.55), (0.55, 0.45, 0.6), "wall", _WOOD, (0, 2), 0.8),
        FurnitureSpec("wardrobe", (1.0, 0.55, 1.9), (1.6, 0.6, 2.1), "wall", _WOOD, (0, 1), 0.7),
        FurnitureSpec("desk", (1.0, 0.55, 0.75), (1.3, 0.65, 0.78), "wall", _WOOD, (0, 1), 0.3),
        FurnitureSpec("rug", (1.2, 0.8, 0.02), (2.0, 1.4, 0.02), "floor", ("beige", "pink", "blue", "grey"), (0, 1),
                      0.5, obstacle=False),
        FurnitureSpec("window", (1.0, 0.04, 1.0), (1.4, 0.05, 1.2), "mounted", ("white",), (0, 1), 0.7, y0=0.9,
                      obstacle=False),
        *_COMMON_DECOR,
    ),
    "bathroom": (
        FurnitureSpec("toilet", (0.4, 0.65, 0.75), (0.45, 0.7, 0.8), "wall", ("white",), (1, 1)),
        FurnitureSpec("sink", (0.55, 0.45, 0.85), (0.8, 0.5, 0.9), "wall", ("white",), (1, 1)),
        FurnitureSpec("bathtub", (1.5, 0.7, 0.55), (1.7, 0.8, 0.6), "wall", ("white",), (0, 1), 0.6),
        FurnitureSpec("shower", (0.8, 0.8, 2.0), (0.9, 0.9, 2.1), "corner", ("grey",), (0, 1), 0.5),
        FurnitureSpec("mirror", (0.5, 0.04, 0.6), (0.8, 0.05, 0.8), "mounted", ("grey",), (1, 1), 1.0, y0=1.2,
                      obstacle=False),
    ),
    "office": (
        FurnitureSpec("desk", (1.2, 0.6, 0.75), (1.6, 0.8, 0.78), "wall", _WOOD, (1, 1)),
        FurnitureSpec("office chair", (0.55, 0.55, 1.0), (0.6, 0.6, 1.1), "centre", ("black", "grey", "blue"), (1, 1)),
        FurnitureSpec("bookshelf", (0.8, 0.35, 1.8), (1.4, 0.4, 2.1), "wall", _WOOD, (1, 2)),
        FurnitureSpec("window", (1.0, 0.04, 1.0), (1.4, 0.05, 1.2), "mounted", ("white",), (0, 1), 0.7, y0=0.9,
                      obstacle=False),
        *_COMMON_DECOR,
    ),
    "laundry room": (
        FurnitureSpec("washing machine", (0.6, 0.6, 0.85), (0.65, 0.65, 0.9), "wall", ("white",), (1, 1)),
        FurnitureSpec("dryer", (0.6, 0.6, 0.85), (0.65, 0.65, 0.9), "wall", ("white", "grey"), (0, 1), 0.8),
        FurnitureSpec("sink", (0.5, 0.45, 0.85), (0.7, 0.5, 0.9), "wall", ("white", "grey"), (0, 1), 0.6),
        FurnitureSpec("cabinet", (0.8, 0.45, 1.8), (1.2, 0.5, 2.0), "wall", ("white", "grey"), (0, 1), 0.6),
    ),
    "closet": (
        FurnitureSpec("shelf", (0.8, 0.4, 1.8), (1.4, 0.45, 2.1), "wall", _WOOD, (1, 2)),
    ),
}

def _extend(base: dict[str, tuple[FurnitureSpec, ...]], extra: dict[str, tuple[FurnitureSpec, ...]]
            ) -> dict[str, tuple[FurnitureSpec, ...]]:
    """``base`` with ``extra``'s specs appended per room type (new specs come last, so each room draws
    ``base``'s specs first)."""
    return {room: specs + extra.get(room, ()) for room, specs in base.items()}


# More of the R2R object words a one-storey house can hold (docs/data.md, "What R2R instructions talk
# about", and the clause bank's slot words): lamps, stools round a kitchen island, benches, dressers, columns,
# ottomans and more chairs. Opt-in per world manifest (``generator.catalog: r2r``); ``FURNITURE`` stays the
# default so the worlds built with it regenerate unchanged.
_LAMP = FurnitureSpec("lamp", (0.3, 0.3, 1.4), (0.4, 0.4, 1.7), "corner", ("white", "black", "beige"), (0, 1), 0.6)
_CHAIR = FurnitureSpec("chair", (0.45, 0.45, 0.9), (0.5, 0.5, 1.0), "corner", _WOOD, (0, 1), 0.5)
FURNITURE_R2R: dict[str, tuple[FurnitureSpec, ...]] = _extend(FURNITURE, {
    "hallway": (
        FurnitureSpec("bench", (0.9, 0.4, 0.45), (1.4, 0.45, 0.5), "wall", _WOOD + ("red", "blue"), (0, 1), 0.5),
        FurnitureSpec("column", (0.3, 0.3, 2.5), (0.35, 0.35, 2.5), "corner", ("white", "grey"), (0, 1), 0.3),
        _LAMP,
    ),
    "living room": (
        _LAMP,
        FurnitureSpec("ottoman", (0.5, 0.5, 0.4), (0.7, 0.7, 0.45), "centre", _SOFT, (0, 1), 0.4),
        FurnitureSpec("column", (0.3, 0.3, 2.5), (0.35, 0.35, 2.5), "corner", ("white", "grey"), (0, 2), 0.3),
        FurnitureSpec("bench", (1.0, 0.4, 0.45), (1.4, 0.45, 0.5), "wall", _WOOD, (0, 1), 0.3),
    ),
    "dining room": (_LAMP, FurnitureSpec("bench", (1.0, 0.4, 0.45), (1.4, 0.45, 0.5), "wall", _WOOD, (0, 1), 0.3)),
    "kitchen": (
        FurnitureSpec("kitchen island", (1.2, 0.7, 0.9), (1.8, 0.9, 0.92), "centre", ("white", "grey", "brown",
                      "black"), (0, 1), 0.6, top_colour="grey"),
        FurnitureSpec("stool", (0.35, 0.35, 0.75), (0.4, 0.4, 0.8), "chairs", ("black", "brown", "white"), (2, 3),
                      around="kitchen island"),
        _LAMP,
    ),
    "bedroom": (_LAMP, _CHAIR,
                FurnitureSpec("dresser", (0.9, 0.45, 0.8), (1.4, 0.5, 1.0), "wall", _WOOD, (0, 1), 0.6)),
    "office": (_LAMP, _CHAIR),
    "bathroom": (FurnitureSpec("cabinet", (0.5, 0.35, 0.8), (0.8, 0.4, 0.9), "wall", ("white", "brown"), (0, 1), 0.4),),
    "closet": (_LAMP,),
})
FURNITURE_SETS: dict[str, dict[str, tuple[FurnitureSpec, ...]]] = {"default": FURNITURE, "r2r": FURNITURE_R2R}
"""Furniture catalogs by the name a world manifest gives (``generator.catalog``; default ``"default"``)."""

CATEGORIES: tuple[str, ...] = tuple(
    sorted({spec.category for specs in FURNITURE.values() for spec in specs} | {"door"})
)
