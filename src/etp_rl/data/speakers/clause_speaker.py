"""An R2R-worded speaker: instructions composed from clauses mined from R2R train (``clause_bank``).

"Turn around. Exit the bedroom and make a left into the hallway. Walk straight past the brown bench on your
left, then wait by the white fridge in the kitchen."

For each step of the path (the start turn, leaving the start room, each room entered, a landmark passed, the
stop) it draws a mined clause of that type whose slots it can fill with facts of this path: the room of the
step, the turn into it, the kind of crossing (door or opening), a landmark visible on that stretch with its
colour and side, the goal room and the stop landmark. Clauses whose slots it cannot fill truthfully are never
drawn; literal words that constrain a fact ("straight", "slight", "sharp", "around") must agree with it too.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .clause_bank import dangling_pronoun, dir_role, load_bank
from .description import LandmarkMention, PathDescription, PathSegment
from .r2r_words import DOOR_WORDS, OBJECT_PHRASES, PLURAL_OBJECTS, ROOM_PHRASES, turns_around

__all__ = ["JOINERS", "ClauseSpeaker", "door_words", "object_words", "room_words"]

_SPELLED = {"dinning room", "bed room", "bath room", "hall way", "door way", "fire place", "night stand",
            "arm chair", "entry way", "door frame", "doorframe", "walk in closet", "doors", "dining",
            "living", "laundry"}  # annotators' spellings: recognised, not said


JOINERS = (", ", " and ", " then ", ", then ")  # what joins the clauses of one sentence


def room_words(room: str) -> tuple[str, ...]:
    """Words that name the house room type ``room``."""
    return tuple(p for p, r in ROOM_PHRASES.items() if r == room and p not in _SPELLED) or (room,)


def object_words(category: str, plural: bool = False, one_word: bool = False) -> tuple[str, ...]:
    """Words that name the catalog ``category`` ("table" for any table, "coffee table" for coffee tables only);
    ``one_word``: single words only (after a room word: "the kitchen counter", not "the kitchen kitchen
    counter")."""
    out = tuple(p for p, cats in OBJECT_PHRASES.items() if category in cats and p not in _SPELLED
                and (p in PLURAL_OBJECTS) == plural and (not one_word or " " not in p))
    return out or ((category + "s",) if plural else (category,))


def door_words(crossing: str) -> tuple[str, ...]:
    """Words that fill ``{DOOR}`` for a ``crossing``: ``("door",)`` for a door, the opening words (doorway,
    archway, ...) for an open-plan opening."""
    if crossing == "door":
        return ("door",)
    return tuple(p for p, k in DOOR_WORDS.items() if k == "opening" and p not in _SPELLED and p != "doorways")


@dataclass(frozen=True)
class _Template:
    """A bank template with what the speaker checks of it precomputed."""

    text: str
    weight: float
    slots: frozenset
    role: str | None

    @classmethod
    def of(cls, text: str, weight: float) -> _Template:
        toks = text.split()
        return cls(text, weight, frozenset(w for w in toks if w.startswith("{")), dir_role(toks))


_NAMING = frozenset({"{ROOM}", "{DOOR}", "{OBJ}", "{OBJS}", "{COLOUR}"})  # the slots that name a place or thing


@dataclass
class _Facts:
    """What one clause may say: the room, the turn into it, the crossing, a landmark (and how many alike)."""

    room: str | None = None
    turn: str | None = None
    crossing: str | None = None  # "door" | "opening" | None
    landmark: LandmarkMention | None = None
    alike: int = 1
    used: set = field(default_factory=set)


def _turn_ok(text: str, turn: str | None, has_dir: bool) -> bool:
    """The literal turn words of ``text`` agree with the turn class ``turn``."""
    t = turn or "straight"
    toks = text.split()
    w = set(toks)
    if "u" in w:  # "make a u turn"
        return t == "around" and not has_dir
    if any(turns_around(toks, i) for i in range(len(toks))) and not has_dir:
        return t == "around"
    if has_dir:
        if t in ("straight", "around"):
            return False
        if w & {"slight", "slightly", "veer", "bear"}:
            return t.startswith("slight")
        if w & {"sharp", "hard"}:
            return not t.startswith("slight")
        return True
    if w & {"straight"}:
        return t == "straight"
    return True


class ClauseSpeaker:
    """R2R-worded instructions from a :class:`PathDescription`, made of mined clause templates.

    Args:
        seed: seeds the wording when no ``rng`` is passed to :meth:`speak`.
        bank: a clause bank (``clause_bank.load_bank()``; default: the committed one).
        weight_power: a template is drawn with weight ``count ** weight_power`` (0: all alike, 1: as in R2R).
        slot_weight: and times ``slot_weight ** k``, where k of its room, door, object and colour slots are
            filled (1: as mined; > 1 prefers the clauses that name the path's rooms and things over the vague
            ones, "Walk into room.", "Stop here.", whenever the step has those facts).
        dangling_pronouns: also draw the templates whose "it" / "them" stands for a thing they do not name
            ("walk up them", "stop when you reach it": ``clause_bank.dangling_pronoun``; 90 of the bank's
            templates). The ``house_r2rlang`` world's episodes were spoken with them.

    Examples:
        >>> from etp_rl.data.speakers import PathDescription, PathSegment
        >>> from etp_rl.data.speakers.faithfulness import check_instruction
        >>> d = PathDescription((PathSegment("kitchen", "left", 1.6, 2.0, False),
        ...                      PathSegment("hallway", "right", -1.6, 5.0, True)), "left", None, "hallway", 7.0)
        >>> text = ClauseSpeaker(seed=1).speak(d)
        >>> check_instruction(text, d), "right" in text.lower() or "hall" in text.lower()
        ([], True)
    """

    task_id = 1  # R2R-style

    def __init__(self, seed: int = 0, bank: dict | None = None, weight_power: float = 0.3,
                 slot_weight: float = 1.0, dangling_pronouns: bool = False) -> None:
        if slot_weight <= 0:
            raise ValueError(f"slot_weight={slot_weight} must be > 0 (1 draws the templates as mined)")
        self.seed = int(seed)
        self.slot_weight = float(slot_weight)
        bank = bank if bank is not None else load_bank()
        self.by_type: dict[str, list[_Template]] = {}
        for t in bank["templates"]:
            if not dangling_pronouns and dangling_pronoun(t["text"].split()):
                continue
            self.by_type.setdefault(t["type"], []).append(_Template.of(t["text"], float(t["count"]) ** weight_power))
        self._cands: dict[tuple, tuple[list[_Template], np.ndarray]] = {}

    # -- one clause -----------------------------------------------------------------------------------------
    @staticmethod
    def _fillable(t: _Template, f: _Facts) -> bool:
        has = t.slots
        if "{ROOM}" in has and f.room is None:
            return False
        if "{DOOR}" in has and f.crossing is None:
            return False
        if ("{OBJ}" in has or "{OBJS}" in has) and f.landmark is None:
            return False
        if "{OBJS}" in has and f.alike < 2:
            return False
        if "{COLOUR}" in has and (f.landmark is None or f.landmark.colour is None):
            return False
        if t.role == "side" and (f.landmark is None or f.landmark.relation not in ("left", "right")):
            return False
        return _turn_ok(t.text, f.turn, t.role == "turn")

    def _fill(self, text: str, f: _Facts, pick) -> str | None:
        out = []
        toks = text.split()
        for j, w in enumerate(toks):
            if w == "{ROOM}":
                out.append(pick(room_words(f.room)))
            elif w == "{DOOR}":
                out.append(pick(door_words(f.crossing)))
            elif w in ("{OBJ}", "{OBJS}"):
                after_room = j > 0 and toks[j - 1] == "{ROOM}"
                names = object_words(f.landmark.category, w == "{OBJS}", after_room)
                obj = pick(names)
                if after_room and _joins_another(out[-1], obj, f.landmark.category):
                    ok = [x for x in names if not _joins_another(out[-1], x, f.landmark.category)]
                    if not ok:  # "office" + "chair" names an office chair, not this chair: no truthful fill
                        return None
                    obj = pick(ok)
                out.append(obj)
            elif w == "{COLOUR}":
                out.append(f.landmark.colour)
            elif w == "{DIR}":
                out.append(f.landmark.relation if dir_role(text.split()) == "side" else f.turn.split("_")[-1])
            else:
                out.append(w)
        for i in range(len(out) - 1):  # a / an before the filled word
            if out[i] in ("a", "an"):
                out[i] = "an" if out[i + 1][0] in "aeiou" else "a"
        return " ".join(out)

    def _clause(self, kind: str, f: _Facts, rng: np.random.Generator, pick) -> str | None:
        lm = f.landmark
        key = (kind, f.room is not None, f.crossing, f.turn, lm is not None, lm is not None and lm.colour is not None,
               lm.relation if lm is not None else None, f.alike >= 2)
        if key not in self._cands:
            ts = [t for t in self.by_type.get(kind, ()) if self._fillable(t, f)]
            w = np.array([t.weight * self.slot_weight ** len(t.slots & _NAMING) for t in ts])
            self._cands[key] = (ts, w / w.sum() if len(ts) else w)
        ts, p = self._cands[key]
        if not ts:
            return None
        for _ in range(10):  # a draw whose words would join into another object's name is drawn again
            text = self._fill(ts[int(rng.choice(len(ts), p=p))].text, f, pick)
            if text is not None:
                return text
        return None

    # -- a whole instruction --------------------------------------------------------------------------------
    def _plan(self, desc: PathDescription, rng: np.random.Generator) -> list[tuple[str, _Facts]]:
        segs: list[PathSegment] = list(desc.segments)
        stop = desc.stop_landmark
        steps: list[tuple[str, _Facts]] = []

        def landmark(seg: PathSegment, used: set) -> tuple[LandmarkMention | None, int]:
            for lm in seg.landmarks:
                key = (lm.category, lm.colour)
                if key in used or (stop is not None and key == (stop.category, stop.colour)):
                    continue
                used.add(key)
                return lm, sum(1 for m in seg.landmarks if m.category == lm.category)
            return None, 1

        def on_path(lm: LandmarkMention) -> str | None:  # a landmark's room is named only if the path enters it
            return lm.room if lm.room in desc.rooms else None

        used: set = set()
        if desc.start_turn != "straight":
            steps.append(("start", _Facts(turn=desc.start_turn)))
        elif rng.random() < 0.5:
            steps.append(("walk", _Facts()))
        if len(segs) > 1:
            nxt = segs[1]
            steps.append(("exit", _Facts(room=segs[0].room, turn=nxt.turn, crossing=_crossing(nxt))))
        if rng.random() < 0.6:
            lm, n = landmark(segs[0], used)
            if lm is not None:
                steps.append(("pass", _Facts(landmark=lm, alike=n, room=on_path(lm), turn=segs[0].turn)))
        middle = list(range(1, len(segs)))
        if len(middle) > 2:
            keep = [int(rng.integers(len(middle) - 1)), len(middle) - 1]
            middle = [middle[i] for i in keep]
        for k in middle:
            seg = segs[k]
            f = _Facts(room=seg.room, turn=seg.turn, crossing=_crossing(seg))
            r = rng.random()
            if seg.turn != "straight" and r < 0.3:
                steps.append(("turn", f))
            elif f.crossing is not None and r < 0.45:
                steps.append(("door", f))
                steps.append(("enter", _Facts(room=seg.room)))
                continue
            steps.append(("along" if seg.room == "hallway" and rng.random() < 0.5 else "enter", f))
            if rng.random() < 0.35:
                lm, n = landmark(seg, used)
                if lm is not None:
                    steps.append(("pass", _Facts(landmark=lm, alike=n, room=on_path(lm))))
        steps.append(("stop", _Facts(room=desc.goal_room, landmark=stop)))
        return steps

    def speak(self, desc: PathDescription, rng: np.random.Generator | None = None) -> str:
        """One instruction for ``desc`` (about 20-35 words)."""
        if not desc.segments:
            raise ValueError("ClauseSpeaker: the path description has no segments")
        rng = rng if rng is not None else np.random.default_rng(self.seed)
        best = None
        for _ in range(10):
            text = self._once(desc, rng)
            n = len(text.split())
            if 20 <= n <= 35:
                return text
            if best is None or abs(n - 27) < abs(len(best.split()) - 27):
                best = text
        return best

    def _once(self, desc: PathDescription, rng: np.random.Generator) -> str:
        pick = lambda xs: xs[int(rng.integers(len(xs)))]
        clauses = []
        for kind, f in self._plan(desc, rng):
            c = self._clause(kind, f, rng, pick)
            if c is None and kind in ("along", "turn"):
                c = self._clause("enter", f, rng, pick)
            if c is not None:
                clauses.append(c)
        return _render(clauses, rng)


def _joins_another(room_word: str, obj_word: str, category: str) -> bool:
    """``room_word obj_word`` is itself the name of an object that is not of ``category`` ("office chair" for
    an armchair in the office, "dining room table" for a plain table)."""
    joined = OBJECT_PHRASES.get(f"{room_word} {obj_word}")
    return joined is not None and category not in joined


def _crossing(seg: PathSegment) -> str | None:
    return "door" if seg.through_door else ("opening" if seg.through_opening else None)


def _render(clauses: list[str], rng: np.random.Generator) -> str:
    """Sentences of one to three clauses joined by ", ", " and ", " then "."""
    out, cur = [], []
    for i, c in enumerate(clauses):
        cur.append(c)
        if i == len(clauses) - 1 or (len(cur) >= 1 and rng.random() < 0.45) or len(cur) == 3:
            s = cur[0]
            for c2 in cur[1:]:
                s += JOINERS[int(rng.integers(len(JOINERS)))] + c2
            out.append(s[0].upper() + s[1:] + ".")
            cur = []
    return " ".join(out)
