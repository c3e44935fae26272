"""How many distinct words can a truthful clause speaker ever write? The vocabulary bound of the clause bank.

    python -m etp_rl.data.speakers.vocabulary_bound    # --r2r <data root>/r2r/R2R_train.json (train only)

The clause speaker says only the literal words of usable templates and the words it fills slots with, so
their union bounds the distinct words of any instruction set it writes, however many it writes. For every
clause of R2R train the miner records *all* the reasons it is unusable (``clause_bank.mined_clauses``). They
fall into the facts a house or its path description would need (``FACTS``) and the ones no fact can mend
(typos and rare words, fragments, negations, whole instructions). Adding the facts one after another gives
the bound that a house holding them could reach. Words are counted with ``language_stats``'s tokenizer.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections import Counter
from collections.abc import Iterable
from pathlib import Path

from ...paths import data_root
from .clause_bank import mined_clauses, read_train
from .clause_speaker import JOINERS, door_words, object_words, room_words
from .r2r_words import COLOUR_WORDS, NUMBER_WORDS, OBJECT_PHRASES, ORDINAL_WORDS, ROOM_PHRASES

__all__ = ["FACTS", "bank_clauses", "bound_table", "fact_of", "filler_words", "main", "vocabulary_bound"]

# fact group -> what the house or the path description would have to record (added in this order)
FACTS: dict[str, str] = {
    "objects": "every object and attribute R2R names "
               "(vases, statues, ...; glass, wooden, large, round, open, ...)",
    "counts": "ordinals and counts (the second door, three steps, ten feet)",
    "places": "where things are on the path (sides of rooms and doors, turns at objects, the goal's door, "
              "door and wall colours, several rooms or objects in one clause)",
    "rooms": "the room types a house has not (bar, gym, library, pantry, foyer, ...)",
    "stairs": "stairs and other floors",
    "outdoors": "the outdoors (patio, pool, balcony, front door, ...)",
}
_WORD = re.compile(r"[a-z]+")
_UNUSABLE_FACT = {"stairs or another floor": "stairs", "outdoors or outside the house": "outdoors",
                  "a room type the house has not": "rooms",
                  "an object or attribute the house has not": "objects",
                  "a count or distance the path description does not record": "counts"}
_NEVER = ("a rare word", "a fragment", "the whole instruction", "longer than", "no clause type", "a negation")


def fact_of(reason: str) -> str | None:
    """The ``FACTS`` group that would make a clause with this ``reason`` usable (None: no fact can)."""
    if reason in _UNUSABLE_FACT:
        return _UNUSABLE_FACT[reason]
    if reason.startswith(_NEVER):
        return None
    if reason.startswith(("an ordinal", "a count")):
        return "counts"
    if reason.startswith("a thing the house has not"):
        return "objects"
    return "places"  # the slot reasons: sides, turns or stops at objects and doors, several slots, colours


def filler_words() -> set[str]:
    """Every word the clause speaker adds to its templates: slot fillers (room, object and door names,
    colours, left/right) and the words that join clauses ("and", "then")."""
    names = [p for r in set(ROOM_PHRASES.values()) for p in room_words(r)]
    names += [p for c in {c for cats in OBJECT_PHRASES.values() for c in cats} for pl in (False, True)
              for p in object_words(c, pl)]
    names += [*door_words("door"), *door_words("opening"), *set(COLOUR_WORDS.values()), "left", "right"]
    names += JOINERS
    return {w for p in names for w in _WORD.findall(p)}


def _clause_words(tokens: list[str], clause: str) -> set[str]:
    """The words a clause adds: its literal template words, and its ordinal / number words (slots no house
    fills today)."""
    out = {w for t in tokens if not t.startswith("{") for w in _WORD.findall(t)}
    if "{ORD}" in tokens or "{NUM}" in tokens:
        out |= {w for w in _WORD.findall(clause) if w in ORDINAL_WORDS or w in NUMBER_WORDS}
    return out


def vocabulary_bound(clauses: Iterable[tuple[frozenset, set[str]]], facts: set[str]) -> tuple[set[str], int]:
    """``(words, usable)``: the words a speaker could write, and how many clauses it could use, if the house
    recorded ``facts``. ``clauses``: ``(needed facts, words)`` per R2R clause (a None fact: never usable)."""
    out = filler_words()
    usable = 0
    for need, ws in clauses:
        if need <= facts:
            usable += 1
            out |= ws
    return out, usable


def bank_clauses(instructions: list[str]) -> list[tuple[frozenset, set[str]]]:
    """``(needed facts, words)`` of every clause of ``instructions`` (the input of ``vocabulary_bound``)."""
    return [(frozenset(fact_of(r) for r in reasons), _clause_words(toks, c))
            for _, toks, reasons, c in mined_clauses(instructions)]


def bound_table(instructions: list[str]) -> list[dict]:
    """One row per cumulative step of ``FACTS`` (the first: the house as it is): usable clauses, their share,
    the distinct-word bound, the bound with that fact alone added to the house as it is (``alone``), and the
    count of R2R words seen 5 or more times (``ceiling``)."""
    clauses = bank_clauses(instructions)
    freq = Counter(w for t in instructions for w in _WORD.findall(t.lower()))
    ceiling = sum(1 for n in freq.values() if n >= 5)
    rows, facts = [], set()
    for name in (None, *FACTS):
        if name is not None:
            facts.add(name)
        ws, usable = vocabulary_bound(clauses, facts)
        alone = len(vocabulary_bound(clauses, {name} if name else set())[0])
        rows.append({"added": name, "facts": sorted(facts), "usable_clauses": usable, "clauses": len(clauses),
                     "usable_share": usable / len(clauses), "distinct_words": len(ws), "alone": alone,
                     "ceiling": ceiling})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--r2r", default=str(data_root() / "r2r" / "R2R_train.json"),
                    help="R2R_train.json (train only)")
    ap.add_argument("--json", action="store_true", help="print the rows as JSON instead of a table")
    args = ap.parse_args(argv)
    try:
        rows = bound_table(read_train(Path(args.r2r)))
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    print("| facts added (cumulative) | usable clauses | share | distinct-word bound | this fact alone |\n"
          "|---|---|---|---|---|")
    for r in rows:
        what = "the house as it is" if r["added"] is None else "+ " + FACTS[r["added"]]
        print(f"| {what} | {r['usable_clauses']:,} | {r['usable_share']:.1%} | {r['distinct_words']:,} | "
              f"{r['alone']:,} |")
    print(f"\nR2R train words seen 5 or more times: {rows[0]['ceiling']:,} "
          "(the miner leaves rarer ones out: mostly typos)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
