"""Check an instruction against its path: every room, object, colour, door and direction word must be true.

The checker parses the text itself (the word lists of ``r2r_words``, the clause splitter of ``clause_bank``)
and knows nothing of the speaker that wrote it. Per clause:

* a room word names a room the path passes through; after "exit"/"leave"/"out of" a room the path leaves;
* an object word names a landmark visible on the path (``PathDescription``); a colour word just before it
  names that landmark's colour; a plural names a kind seen at least twice on one stretch; in a stop clause
  the object is the stop landmark;
* a colour word always names the colour of the object after it;
* "door" needs a door crossing on the path, "doorway" / "archway" / "opening" a door or opening crossing;
* "left"/"right" after "on your"/"to the" with an object before it is that object's side; otherwise it is the
  side of a turn of the path; "turn around" (without left/right) needs a turn-around;
* words naming stairs, the outdoors, things the house has not, ordinals or counts are always violations.
"""

from __future__ import annotations

from collections.abc import Iterable

from .clause_bank import split_clauses
from .description import PathDescription
from .r2r_words import (
    COLOUR_WORDS,
    DOOR_WORDS,
    NUMBER_WORDS,
    OBJECT_PHRASES,
    ORDINAL_WORDS,
    PLURAL_OBJECTS,
    ROOM_PHRASES,
    UNUSABLE,
    is_adverbial_right,
    match_phrases,
    turns_around,
    words,
)

__all__ = ["check_instruction", "count_violations"]

_EXIT = ("exit", "exiting", "leave", "leaving", "out")
_STOP = ("stop", "wait", "halt", "stand", "pause")  # as clause_bank's stop type


def check_instruction(text: str, desc: PathDescription) -> list[str]:
    """The violations of ``text`` against ``desc`` (an empty list: every checked word is true)."""
    rooms = set(desc.rooms)
    left_rooms = set(desc.rooms[:-1])
    lms = [lm for s in desc.segments for lm in s.landmarks]
    stop = desc.stop_landmark
    if stop is not None:
        lms.append(stop)
    turns = [desc.start_turn] + [s.turn for s in desc.segments[1:]]
    sides = {t.split("_")[-1] for t in turns if t not in ("straight", "around")}
    doors = any(s.through_door for s in desc.segments[1:])
    openings = doors or any(s.through_opening for s in desc.segments[1:])
    plural = {lm.category for s in desc.segments for lm in s.landmarks
              if sum(m.category == lm.category for m in s.landmarks) >= 2}
    out: list[str] = []
    for clause in split_clauses(text):
        toks = words(clause)
        kinds: dict[int, tuple[int, str, str]] = {}
        taken = [False] * len(toks)
        for table, kind in ((OBJECT_PHRASES, "obj"), (ROOM_PHRASES, "room"), (DOOR_WORDS, "door")):
            free = [t if not taken[i] else "\0" for i, t in enumerate(toks)]
            for s, e, p in match_phrases(free, table):
                kinds[s] = (e, kind, p)
                for k in range(s, e):
                    taken[k] = True
        is_stop = any(w in _STOP for w in toks)
        objects_before: list[tuple[str, ...]] = []
        i = 0
        while i < len(toks):
            w = toks[i]
            if i in kinds:
                e, kind, p = kinds[i]
                if kind == "room":
                    room = ROOM_PHRASES[p]
                    if room not in rooms:
                        out.append(f"room {p!r} is not on the path {sorted(rooms)} ({clause!r})")
                    elif any(x in _EXIT for x in toks[max(0, i - 4):i]) and room not in left_rooms:
                        out.append(f"leaves {p!r}, which the path does not leave ({clause!r})")
                elif kind == "door":
                    ok = doors if DOOR_WORDS[p] == "door" else openings
                    if not ok:
                        out.append(f"{p!r}: the path crosses no {DOOR_WORDS[p]} ({clause!r})")
                else:
                    cats = OBJECT_PHRASES[p]
                    colour = next((COLOUR_WORDS[x] for x in toks[max(0, i - 2):i] if x in COLOUR_WORDS), None)
                    pool = [stop] if is_stop and stop is not None else ([] if is_stop else lms)
                    match = [m for m in pool if m.category in cats and (colour is None or m.colour == colour)]
                    if not match:
                        what = f"{colour} {p}" if colour else p
                        out.append(f"object {what!r} is not {'the stop landmark' if is_stop else 'seen on the path'}"
                                   f" ({clause!r})")
                    if p in PLURAL_OBJECTS and not set(cats) & plural:
                        out.append(f"{p!r}: no stretch of the path shows two of them ({clause!r})")
                    objects_before.append(cats)
                i = e
                continue
            if w in COLOUR_WORDS:
                nxt = [kinds[j][1] for j in range(i + 1, min(i + 3, len(toks))) if j in kinds]
                if "obj" not in nxt:
                    out.append(f"colour {w!r} names no object ({clause!r})")
            elif w in ("left", "right") and not is_adverbial_right(toks, i):
                side_of_obj = i >= 2 and toks[i - 2] in ("on", "to", "at") and toks[i - 1] in ("your", "the") \
                    and objects_before
                if side_of_obj:
                    if not any(m.relation == w and m.category in cats for cats in objects_before for m in lms):
                        out.append(f"no object named here is on the {w} ({clause!r})")
                elif w not in sides:
                    out.append(f"the path never turns {w} ({clause!r})")
            elif w == "around" and turns_around(toks, i) and "around" not in turns and \
                    not {"left", "right"} & set(toks):  # "make a left turn around the corner" is a left turn
                out.append(f"the path has no turn around ({clause!r})")
            elif w == "u" and toks[i + 1:i + 2] == ["turn"] and "around" not in turns:
                out.append(f"the path has no u-turn ({clause!r})")
            elif w in UNUSABLE or (w in ORDINAL_WORDS and not (w == "first" and i == 0)) or \
                    (w in NUMBER_WORDS and not (w == "one" and toks[i + 1:i + 2] in (["more"], ["of"]))):
                out.append(f"{w!r} names something the path does not have ({clause!r})")
            i += 1
    return out


def count_violations(texts: Iterable[str], descs: Iterable[PathDescription]) -> int:
    """Total violations over paired instructions and path descriptions (0: every instruction is faithful)."""
    return sum(len(check_instruction(t, d)) for t, d in zip(texts, descs, strict=True))
