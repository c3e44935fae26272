"""Mine R2R train instructions into a bank of typed clause templates (rule-based, deterministic).

    python -m etp_rl.data.speakers.clause_bank      # --r2r <data root>/r2r/R2R_train.json (the default; docs/data.md)

Each instruction is split into clauses (at ``. , ; ! ?``, "and", "then"); each clause gets a type (``start``
turn, ``exit`` a room, ``along`` a room, ``pass`` a landmark, ``door``, ``enter`` a room, ``turn``, ``walk``,
``stop``); the words naming rooms, objects, colours, directions, doors, ordinals and counts become typed slots
(``{ROOM}``, ``{OBJ}``, ``{OBJS}`` (plural), ``{COLOUR}``, ``{DIR}``, ``{DOOR}``, ``{ORD}``, ``{NUM}``) and every
other word stays as the annotator wrote it (lower case). A clause is *usable* when a one-storey house path can
make every slot true: no stairs, no outdoors, no object or attribute the house has not, no ordinals or counts,
and a slot combination the clause speaker knows how to fill. The bank keeps the usable templates with their
frequency and the number of unusable clauses by reason. Only the train file is ever read.
"""

from __future__ import annotations

import argparse
import gzip
import json
import re
import sys
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

from ...paths import data_root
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
    words,
)

__all__ = [
    "BANK_PATH",
    "BANK_VERSION",
    "CLAUSE_TYPES",
    "clause_type",
    "dangling_pronoun",
    "dir_role",
    "load_bank",
    "mine_bank",
    "mined_clauses",
    "read_train",
    "save_bank",
    "split_clauses",
    "template_of",
    "word_reasons",
]

BANK_VERSION = 1
BANK_PATH = Path(__file__).with_name("r2r_clauses.json.gz")
CLAUSE_TYPES = ("start", "exit", "enter", "along", "door", "pass", "turn", "walk", "stop")
SLOTS = ("ROOM", "OBJ", "OBJS", "COLOUR", "DIR", "DOOR", "ORD", "NUM")

_SPLIT = re.compile(r"[.,;!?:()\"]+|\band then\b|\bthen\b|\band\b", re.IGNORECASE)
# words that may follow "the"/"a" without naming something the path description lacks
SAFE_NOUNS = frozenset(
    "room rooms end way middle area corner side front back center centre edge left right direction rest next "
    "other opposite immediate nearest closest far same entire inside start spot point place space turn doors "
    "wall walls floor path hallways bedrooms bathrooms slight hard sharp few very destination u "
    "beginning length current bit quick extreme only".split())
_TYPE_RULES: tuple[tuple[str, re.Pattern], ...] = (
    ("stop", re.compile(r"\b(stop|wait|halt|stand|pause|you are done|you're done|finish|destination|goal)\b")),
    ("exit", re.compile(r"\b(exit|exiting|leave|leaving|out of|out the|outside of|out through)\b")),
    ("enter", re.compile(r"\b(enter|entering|into|in to|inside)\b")),
    ("door", re.compile(r"\{DOOR\}")),
    ("pass", re.compile(r"\b(past|pass|passing|by|between|beside|alongside|around)\b.*\{OBJS?\}|\{OBJS?\}")),
    ("along", re.compile(r"\b(down|along|through|across|up|to the end of|length of)\b.*\{ROOM\}")),
    ("turn", re.compile(r"\b(turn|turning|veer|bear|make a|take a|hang a|go|head|walk)\b.*\{DIR\}|\baround\b")),
    ("walk", re.compile(r"\b(walk|go|continue|head|move|proceed|keep|straight|forward|ahead)\b")),
)
_VERBS = frozenset(
    "walk walking walks go going goes turn turning exit exiting leave leaving enter entering stop wait waiting "
    "continue continuing head heading move moving proceed proceeding pass passing take make keep follow "
    "following cross crossing step stand reach get come pause halt face veer bear hang travel"
    .split())
_DANGLING = frozenset("the a an to of at into with and your by from in on past through toward towards onto "
                      "until for that this is are face facing closest nearest under behind".split())
_AFTER_THE = frozenset("whole very same way first next other far opposite immediate room one".split())
_RARE = 5  # a word seen fewer times in train is a thing the word lists do not know, or a typo
_NOMINAL_MIN = 3  # a word seen after "the"/"a"/"an" this often in train ...
_NOMINAL_SHARE = 0.2  # ... and in this share of its occurrences is a thing a clause names


def split_clauses(text: str) -> list[str]:
    """Clauses of one instruction, lower case, without their leading "and"/"then"."""
    return [c for c in (" ".join(words(p)) for p in _SPLIT.split(text.lower())) if c]


def _nominals(instructions: list[str]) -> set[str]:
    """Words that name things: seen after "the"/"a"/"an" at least ``_NOMINAL_MIN`` times and in at least
    ``_NOMINAL_SHARE`` of their occurrences (so "walk" or "straight" after an odd "the" stay verbs/adverbs)."""
    after: Counter = Counter()
    total: Counter = Counter()
    for t in instructions:
        w = words(t)
        total.update(w)
        for i in range(len(w) - 1):
            if w[i] in ("the", "a", "an", "your"):
                after[w[i + 1]] += 1
    return {w for w, n in after.items() if n >= _NOMINAL_MIN and n >= _NOMINAL_SHARE * total[w]}


def template_of(clause: str, nominals: set[str] = frozenset(), frequency: dict[str, int] | None = None
                ) -> tuple[list[str], str | None]:
    """``(tokens, reason)``: the clause with typed slots, and why it is unusable (None when it is usable)."""
    out, reasons = word_reasons(clause, nominals, frequency)
    reasons += _fragment_reasons(out)
    return out, reasons[0] if reasons else None


def _fragment_reasons(tokens: list[str]) -> list[str]:
    """Why a template is a fragment: no motion or stop verb, or it ends mid-phrase (empty: neither)."""
    out = []
    if not set(tokens) & _VERBS:
        out.append("a fragment without a motion or stop verb")
    if tokens and tokens[-1] in _DANGLING:
        out.append("a fragment that ends mid-phrase")
    return out


def word_reasons(clause: str, nominals: set[str] = frozenset(), frequency: dict[str, int] | None = None
                 ) -> tuple[list[str], list[str]]:
    """``(tokens, reasons)``: the clause with typed slots, and every word-level reason it is unusable, in word
    order (the first is ``template_of``'s reason; ``vocabulary_bound`` reads them all)."""
    toks = words(clause)
    out: list[str] = []
    taken = [False] * len(toks)
    spans = {}
    for table, slot in ((OBJECT_PHRASES, None), (ROOM_PHRASES, "ROOM"), (DOOR_WORDS, "DOOR")):
        free = [t if not taken[i] else "\0" for i, t in enumerate(toks)]
        for s, e, p in match_phrases(free, table):
            if slot is None:
                # "kitchen table" is an object, "kitchen" alone a room: objects win where they overlap
                spans[s] = (e, "OBJS" if p in PLURAL_OBJECTS else "OBJ")
            else:
                spans[s] = (e, slot)
            for k in range(s, e):
                taken[k] = True
    reasons: list[str] = []
    i = 0
    while i < len(toks):
        if i in spans:
            e, slot = spans[i]
            out.append("{" + slot + "}")
            i = e
            continue
        w = toks[i]
        if w in COLOUR_WORDS:
            out.append("{COLOUR}")
        elif w in ("left", "right") and not is_adverbial_right(toks, i):
            out.append("{DIR}")
        elif w in ORDINAL_WORDS and not (w == "first" and i == 0):
            out.append("{ORD}")
            reasons.append("an ordinal (which door / room / turn) the path description does not count")
        elif (w in NUMBER_WORDS and not (w == "one" and i + 1 < len(toks) and toks[i + 1] in ("more", "of"))) or \
                any(ch.isdigit() for ch in w):
            out.append("{NUM}")
            reasons.append("a count or distance the path description does not record")
        else:
            out.append(w)
            if w in UNUSABLE and not (w in ("steps", "step") and i and toks[i - 1] in ("few", "couple", "some")):
                reasons.append(UNUSABLE[w])
            elif w in nominals and w not in SAFE_NOUNS and not w.endswith("ly"):
                reasons.append("a thing the house has not (a word R2R uses as a noun)")
            elif i and toks[i - 1] in ("the", "a", "an", "your") and w not in SAFE_NOUNS and w not in _AFTER_THE:
                reasons.append("a thing the house has not (a word after the/a/your)")
            if frequency is not None and frequency.get(w, 0) < _RARE:  # also after another reason
                reasons.append("a rare word (a thing the word lists do not know, or a typo)")
        i += 1
    for j in range(len(out) - 1, 0, -1):  # "the office room" -> "the {ROOM}"
        if out[j] in ("room", "area") and out[j - 1] == "{ROOM}":
            del out[j]
    return out, reasons


def clause_type(tokens: list[str], first: bool) -> str:
    """The type of a template (``CLAUSE_TYPES``); ``first`` marks an instruction's first clause."""
    s = " ".join(tokens)
    for name, rx in _TYPE_RULES:
        if rx.search(s):
            if first and name == "turn" and "{ROOM}" not in s and "{OBJ" not in s and "{DOOR}" not in s:
                return "start"
            return name
    return "other"


_TURN_VERBS = frozenset("turn turning turns veer veering bear make take hang go head walk keep curve".split())


def dir_role(tokens: list[str]) -> str | None:
    """What the clause's ``{DIR}`` says: ``"turn"`` (a turn verb up to 3 words before it), ``"side"`` (the side
    of the object named before it: "past the {OBJ} on your {DIR}"), ``"other"``; None without ``{DIR}``."""
    if "{DIR}" not in tokens:
        return None
    k = tokens.index("{DIR}")
    before = tokens[max(0, k - 3):k]
    after = tokens[k + 1] if k + 1 < len(tokens) else ""
    if after.startswith("{") or after in ("side", "hand", "corner", "wall", "room", "rooms", "end", "one", "part") \
            or any(w in ("through", "past", "into", "passed") for w in tokens[max(0, k - 2):k]):
        return "other"  # "the left door", "the right side of the room", "through the left": not a turn
    if any(w in _TURN_VERBS for w in before) and not any(w.startswith("{OBJ") for w in before):
        return "turn"
    if k >= 2 and tokens[k - 2] in ("on", "to", "at") and tokens[k - 1] in ("your", "the") and \
            any(w.startswith("{OBJ") for w in tokens[:k]):
        return "side"
    return "other"


_REFERRING = frozenset("of through past into reach reached reaching around up down between before after by near "
                       "behind across towards toward to enter entering exit exiting passed passing pass follow "
                       "beside".split())  # a word after which "it" / "them" names a thing


def dangling_pronoun(tokens: list[str]) -> bool:
    """The clause says "it" or "them" for a thing it does not name before it ("walk up them", "stop when you
    reach them"): in R2R the thing was named in another clause, often one the bank leaves out (stairs)."""
    for i, w in enumerate(tokens):
        if w in ("it", "them") and i > 0 and tokens[i - 1] in _REFERRING:
            named = ("{OBJS}",) if w == "them" else ("{OBJ}", "{ROOM}", "{DOOR}")
            if not any(t in named for t in tokens[:i]):
                return True
    return False


def _slot_reason(kind: str, tokens: list[str]) -> str | None:
    """Why the speaker cannot fill this slot combination (None: it can)."""
    slots = [t[1:-1] for t in tokens if t.startswith("{")]
    n = Counter(slots)
    if kind == "other":
        return "no clause type (no motion or stop word)"
    if any(a == "front" and b in ("{DOOR}", "{OBJ}", "{OBJS}") for a, b in zip(tokens, tokens[1:])):
        return "outdoors or outside the house"
    role = dir_role(tokens)
    if role == "other":
        return "a side of a room or door, or a turn at an object (not recorded)"
    if role == "side" and kind not in ("pass", "stop"):
        return "a side of a room or door, or a turn at an object (not recorded)"
    if role == "turn" and kind in ("pass", "stop"):
        return "a side of a room or door, or a turn at an object (not recorded)"
    if n["ROOM"] > 1 or n["OBJ"] + n["OBJS"] > 1 or n["DOOR"] > 1 or n["DIR"] > 1 or n["COLOUR"] > 1:
        return "more rooms, objects, doors or directions than one clause of the speaker fills"
    if n["COLOUR"] and not n["OBJ"]:
        return "a colour of a door, wall or room (the house records object colours only)"
    if n["COLOUR"]:
        k = tokens.index("{COLOUR}")
        if tokens[k + 1:k + 2] != ["{OBJ}"]:
            return "a colour that does not name the object after it"
    if kind in ("start", "walk") and (n["ROOM"] or n["OBJ"] or n["OBJS"] or n["DOOR"]):
        return "a walk or start clause naming a place"
    if kind == "turn" and (n["OBJ"] or n["OBJS"] or n["DOOR"]):
        return "a turn at an object or door (where on the path is not recorded)"
    if kind in ("exit", "enter", "along") and (n["OBJ"] or n["OBJS"]):
        return "a room change at an object (where on the path is not recorded)"
    if kind == "pass" and (n["DOOR"] or (n["ROOM"] and not n["OBJ"] + n["OBJS"])):
        return "passing a door or room (only landmarks along the path are recorded)"
    if kind == "door" and (n["ROOM"] or n["OBJ"] or n["OBJS"]):
        return "more rooms, objects, doors or directions than one clause of the speaker fills"
    if kind == "stop" and (set(tokens) & {"exit", "exiting", "exited", "leave", "leaving", "out", "outside"} or
                           (n["ROOM"] and set(tokens) & {"before", "past", "towards", "toward"})):
        return "stopping outside or short of a room (the goal is inside it)"
    if set(tokens) & {"not", "don't", "dont", "without", "never", "avoid", "instead", "wrong"}:
        return "a negation (what not to do is not a fact of the path)"
    if kind == "exit" and n["ROOM"]:
        k = tokens.index("{ROOM}")
        if not set(tokens[max(0, k - 3):k]) & {"exit", "exiting", "leave", "leaving", "of", "out"}:
            return "a room named after leaving (the room left must follow the exit word)"
    if kind in ("enter", "along") and set(tokens) & {"exit", "exiting", "leave", "leaving", "out"}:
        return "leaving and entering a room in one clause"
    if any(a in ("past", "pass", "passing", "passed") and "{ROOM}" in tokens[j + 1:j + 3]
           for j, a in enumerate(tokens)):
        return "passing a door or room (only landmarks along the path are recorded)"
    if kind == "stop" and n["OBJS"]:
        return "stopping at several objects"
    if kind == "stop" and n["DOOR"]:
        return "stopping at a door (the goal's door is not recorded)"
    if kind == "stop" and n["DIR"] and not (n["OBJ"] or n["OBJS"]):
        return "a direction at the goal without an object"
    return None


def read_train(r2r_train: str | Path) -> list[str]:
    """The instructions of ``R2R_train.json`` (any other split is refused: the bank never sees val/test)."""
    path = Path(r2r_train)
    if path.name != "R2R_train.json":
        raise ValueError(f"the clause miner reads R2R train only (R2R_train.json), got {path}")
    return [t for e in json.loads(path.read_text()) for t in e["instructions"]]


def mined_clauses(instructions: list[str]) -> Iterator[tuple[str, list[str], list[str], str]]:
    """``(type, tokens, reasons, clause)`` for every clause of ``instructions``. ``reasons`` lists every
    reason the clause is unusable: word-level ones in word order, then clause-level ones (empty when usable).
    The bank counts the first; ``vocabulary_bound`` reads them all."""
    nominals = _nominals(instructions)
    frequency = Counter(w for t in instructions for w in words(t))
    for text in instructions:
        clauses = split_clauses(text)
        for k, c in enumerate(clauses):
            toks, reasons = word_reasons(c, nominals, frequency)
            kind = clause_type(toks, k == 0)
            reasons += _fragment_reasons(toks)
            if len(clauses) == 1:
                reasons.append("the whole instruction is one clause "
                               "(the speaker never copies an instruction)")
            slot = _slot_reason(kind, toks)
            if slot is not None:
                reasons.append(slot)
            if not 1 <= len(toks) <= 16:
                reasons.append("longer than 16 words")
            yield kind, toks, reasons, c


def mine_bank(r2r_train: str | Path) -> dict:
    """The clause bank of ``R2R_train.json``: usable templates (type, tokens, count) and unusable counts."""
    instructions = read_train(r2r_train)
    counts: Counter = Counter()
    unusable: Counter = Counter()
    n_clauses = 0
    for kind, toks, reasons, _ in mined_clauses(instructions):
        n_clauses += 1
        if reasons:
            unusable[reasons[0]] += 1
        else:
            counts[(kind, " ".join(toks))] += 1
    templates = [{"type": k, "text": t, "count": n} for (k, t), n in
                 sorted(counts.items(), key=lambda kv: (CLAUSE_TYPES.index(kv[0][0]), -kv[1], kv[0][1]))]
    return {"version": BANK_VERSION, "source": "R2R_train.json", "instructions": len(instructions),
            "clauses": n_clauses, "usable_clauses": sum(counts.values()),
            "unusable_by_reason": dict(sorted(unusable.items(), key=lambda kv: -kv[1])), "templates": templates}


def save_bank(bank: dict, out: str | Path) -> None:
    """Write ``bank`` as gzip JSON with a fixed mtime, so the same bank gives the same bytes."""
    raw = json.dumps(bank, indent=0, sort_keys=False).encode()
    with open(out, "wb") as fh, gzip.GzipFile(fileobj=fh, mode="wb", mtime=0, filename="") as gz:
        gz.write(raw)


def load_bank(path: str | Path = BANK_PATH) -> dict:
    """The committed (or a given) clause bank."""
    p = Path(path)
    if not p.exists():
        raise ValueError(f"clause bank {p} not found; mine it with python -m etp_rl.data.speakers.clause_bank")
    with gzip.open(p, "rt") as fh:
        bank = json.load(fh)
    if bank.get("version") != BANK_VERSION:
        raise ValueError(f"clause bank {p} has version {bank.get('version')!r}, this code reads {BANK_VERSION}")
    return bank


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--r2r", default=str(data_root() / "r2r" / "R2R_train.json"), help="R2R_train.json (train only)")
    ap.add_argument("--out", default=str(BANK_PATH))
    args = ap.parse_args(argv)
    try:
        bank = mine_bank(args.r2r)
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    save_bank(bank, args.out)
    print(json.dumps({k: v for k, v in bank.items() if k != "templates"} | {"templates": len(bank["templates"])},
                     indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
