"""The base concise R2R-style speaker: rooms, turns, doors and visible landmarks in ~20-30 words.

"Turn around and walk out of the bedroom. Turn left down the hallway past the brown table and stop next to
the green couch in the living room."

Word choice follows the R2R train counts (``docs/data.md``, "What R2R instructions talk about"):
turn/left/right/stop dominate the motion words, then down, wait, through, past, straight; places are named
by their room type ("hallway", "bedroom", ...; "hall" sometimes), objects by their R2R word ("couch",
"table", "sink", ...). It only names what the ``PathDescription`` says is visible.
"""

from __future__ import annotations

import numpy as np

from .description import LandmarkMention, PathDescription, PathSegment

__all__ = ["OBJECT_WORDS", "ROOM_WORDS", "ConciseSpeaker"]

# catalog category -> words an R2R annotator would use
OBJECT_WORDS: dict[str, tuple[str, ...]] = {
    "dining table": ("table", "dining table"), "coffee table": ("coffee table", "table"), "table": ("table",),
    "couch": ("couch", "sofa", "couch"), "armchair": ("chair", "armchair"), "office chair": ("chair",),
    "chair": ("chair",), "bed": ("bed",), "sink": ("sink",), "fireplace": ("fireplace",), "rug": ("rug",),
    "counter": ("counter", "kitchen counter"), "desk": ("desk",), "painting": ("painting", "picture"),
    "mirror": ("mirror",), "window": ("window",), "plant": ("plant", "potted plant"), "piano": ("piano",),
    "tv": ("tv", "television"), "bookshelf": ("bookshelf", "shelves"), "fridge": ("fridge", "refrigerator"),
    "stove": ("stove",), "toilet": ("toilet",), "bathtub": ("bathtub", "tub"), "shower": ("shower",),
    "wardrobe": ("wardrobe", "closet"), "nightstand": ("nightstand",), "cabinet": ("cabinet",),
    "washing machine": ("washing machine", "washer"), "dryer": ("dryer",), "shelf": ("shelves", "shelf"),
    "kitchen island": ("kitchen island", "island"), "stool": ("stool",), "lamp": ("lamp",), "bench": ("bench",),
    "dresser": ("dresser",), "column": ("column", "pillar"), "ottoman": ("ottoman",),
}
ROOM_WORDS: dict[str, tuple[str, ...]] = {
    "hallway": ("hallway", "hallway", "hall"), "living room": ("living room",), "dining room": ("dining room",),
    "kitchen": ("kitchen",), "bedroom": ("bedroom",), "bathroom": ("bathroom",), "office": ("office",),
    "laundry room": ("laundry room",), "closet": ("closet",),
}


class ConciseSpeaker:
    """Concise R2R-like instructions from a :class:`PathDescription`.

    Args:
        seed: seeds the wording when no ``rng`` is passed to :meth:`speak`.

    Examples:
        >>> from etp_rl.data.speakers import LandmarkMention, PathDescription, PathSegment
        >>> sofa = LandmarkMention("couch", "green", "front", 1.0, "living room")
        >>> d = PathDescription((PathSegment("bedroom", "around", 3.1, 2.0, True),
        ...                      PathSegment("hallway", "left", 1.6, 4.0, True),
        ...                      PathSegment("living room", "straight", 0.0, 3.0, False)), "around", sofa,
        ...                     "living room", 9.0)
        >>> text = ConciseSpeaker(seed=0).speak(d)
        >>> "bedroom" in text and "left" in text and "green" in text
        True
    """

    task_id = 1  # R2R-style

    def __init__(self, seed: int = 0) -> None:
        self.seed = int(seed)

    def speak(self, desc: PathDescription, rng: np.random.Generator | None = None) -> str:
        """One instruction for ``desc``."""
        rng = rng if rng is not None else np.random.default_rng(self.seed)
        pick = lambda xs: xs[int(rng.integers(len(xs)))]
        segs = list(desc.segments)
        if not segs:
            raise ValueError("ConciseSpeaker: the path description has no segments")
        sentences: list[str] = []
        first = segs[0]
        lead = _start_turn(desc.start_turn, pick)
        if len(segs) == 1:
            body = pick(["walk", "go", "walk straight", "move forward"])
            lm = _landmark(first, pick, used=set(), exclude=desc.stop_landmark)
            if lm:
                body += f" past the {lm}"
            sentences.append(_join(lead, body))
        else:
            room = _room(first.room, pick)
            body = pick([f"walk out of the {room}", f"exit the {room}", f"leave the {room}",
                         f"walk out of the {room}", f"go out of the {room}"])
            sentences.append(_join(lead, body))
        used: set[str] = set()
        middle = segs[1:]
        # keep at most two rooms after the start; the last one (goal room) is always kept
        if len(middle) > 2:
            keep = [int(rng.integers(len(middle) - 1)), len(middle) - 1]
            middle = [middle[i] for i in keep]
        for i, seg in enumerate(middle):
            last = i == len(middle) - 1
            clause = _enter(seg, pick)
            if (not last and rng.random() < 0.35) or (last and rng.random() < 0.2):
                lm = _landmark(seg, pick, used, exclude=desc.stop_landmark)
                if lm:
                    clause += f" {pick(['past', 'past', 'passing'])} the {lm}"
            sentences.append(clause)
        sentences.append(_stop(desc, pick, rng))
        return _render(sentences, rng)


def _room(room: str, pick) -> str:
    return pick(ROOM_WORDS.get(room, (room,)))


def _obj(lm: LandmarkMention, pick) -> str:
    word = pick(OBJECT_WORDS.get(lm.category, (lm.category,)))
    return f"{lm.colour} {word}" if lm.colour else word


def _start_turn(turn: str, pick) -> str:
    if turn == "straight":
        return ""
    if turn == "around":
        return pick(["turn around", "turn around", "turn all the way around"])
    side = turn.split("_")[-1]
    if turn.startswith("slight"):
        return pick([f"turn slightly {side}", f"veer {side}", f"turn slightly to the {side}"])
    return pick([f"turn {side}", f"turn {side}", f"turn to your {side}", f"turn to the {side}"])


def _enter(seg: PathSegment, pick) -> str:
    room = _room(seg.room, pick)
    hall = seg.room == "hallway"
    into = pick(["down the", "along the"]) if hall else pick(["into the", "into the", "to the"])
    door = seg.through_door and not hall
    if seg.turn == "straight":
        if door:
            return pick([f"go through the door into the {room}", f"walk straight through the door into the {room}",
                         f"continue through the doorway into the {room}"])
        return pick([f"go straight {into} {room}", f"walk straight {into} {room}", f"continue {into} {room}",
                     f"go forward {into} {room}"])
    if seg.turn == "around":
        return f"turn around and go {into} {room}"
    side = seg.turn.split("_")[-1]
    if seg.turn.startswith("slight"):
        verb = pick([f"veer {side}", f"bear {side}", f"go slightly {side}"])
    else:
        verb = pick([f"turn {side}", f"turn {side}", f"make a {side}", f"take a {side}"])
    if door:
        return pick([f"{verb} through the door into the {room}", f"{verb} and walk through the door into the {room}",
                     f"{verb} and enter the {room}"])
    return pick([f"{verb} {into} {room}", f"{verb} and walk {into} {room}", f"{verb} {into} {room}"])


def _landmark(seg: PathSegment, pick, used: set[str], exclude: LandmarkMention | None) -> str | None:
    for lm in seg.landmarks:
        key = f"{lm.colour} {lm.category}"
        if key in used or (exclude is not None and lm.category == exclude.category and lm.colour == exclude.colour):
            continue
        used.add(key)
        return _obj(lm, pick)
    return None


def _stop(desc: PathDescription, pick, rng) -> str:
    verb = pick(["stop", "stop", "stop", "wait", "wait"])
    room = _room(desc.goal_room, pick)
    lm = desc.stop_landmark
    if lm is None:
        return pick([f"{verb} in the {room}", f"{verb} inside the {room}", f"{verb} once you enter the {room}"])
    where = pick(["next to", "next to", "by", "in front of", "near"])
    tail = f" in the {room}" if rng.random() < 0.35 else ""
    return f"{verb} {where} the {_obj(lm, pick)}{tail}"


def _join(a: str, b: str) -> str:
    return f"{a} and {b}" if a else b


def _render(clauses: list[str], rng) -> str:
    """Group clauses into one or two sentences: 'A and B. C, D and stop ...'."""
    clauses = [c for c in clauses if c]
    out: list[str] = []
    cur: list[str] = []
    for i, c in enumerate(clauses):
        cur.append(c)
        last = i == len(clauses) - 1
        if last or (len(cur) >= 2 and rng.random() < 0.55):
            s = cur[0] if len(cur) == 1 else ", ".join(cur[:-1]) + " and " + cur[-1]
            out.append(s[0].upper() + s[1:] + ".")
            cur = []
    return " ".join(out)
