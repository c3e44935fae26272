"""The vocabulary bound of the clause bank: which fact mends which reason, the bound's arithmetic, and on the
real R2R train file: the house as it is gives exactly the bank's words, every word of house_r2rlang lies in
them, and even a house with every fact stays under 1,000 words."""

import gzip
import json
import re
from itertools import pairwise
from pathlib import Path

import pytest

from etp_rl.data.speakers.clause_bank import load_bank, read_train
from etp_rl.data.speakers.vocabulary_bound import (
    FACTS,
    bank_clauses,
    bound_table,
    fact_of,
    filler_words,
    vocabulary_bound,
)
from etp_rl.paths import data_root

R2R = data_root() / "r2r"
WORLD = Path(__file__).resolve().parents[2] / "envs" / "house_r2rlang" / "r2r"
needs_data = pytest.mark.skipif(not (R2R / "R2R_train.json").exists(),
                                reason="no R2R data folder (<data root>/r2r, docs/data.md)")
_WORD = re.compile(r"[a-z]+")


@pytest.mark.parametrize("reason,fact", [
    ("stairs or another floor", "stairs"),
    ("outdoors or outside the house", "outdoors"),
    ("a room type the house has not", "rooms"),
    ("an object or attribute the house has not", "objects"),
    ("a thing the house has not (a word after the/a/your)", "objects"),
    ("an ordinal (which door / room / turn) the path description does not count", "counts"),
    ("a count or distance the path description does not record", "counts"),
    ("a side of a room or door, or a turn at an object (not recorded)", "places"),
    ("stopping at a door (the goal's door is not recorded)", "places"),
    ("a rare word (a thing the word lists do not know, or a typo)", None),
    ("a fragment without a motion or stop verb", None),
    ("a negation (what not to do is not a fact of the path)", None),
    ("the whole instruction is one clause (the speaker never copies an instruction)", None),
])
def test_fact_of_each_reason(reason, fact):
    assert fact_of(reason) == fact


def test_bound_counts_clauses_whose_facts_are_all_there():
    clauses = [(frozenset(), {"walk"}), (frozenset({"stairs"}), {"climb"}),
               (frozenset({"stairs", "objects"}), {"vase"}), (frozenset({None}), {"teh"})]
    base = filler_words()
    ws, n = vocabulary_bound(clauses, set())
    assert n == 1 and ws == base | {"walk"}
    ws, n = vocabulary_bound(clauses, {"stairs"})
    assert n == 2 and ws == base | {"walk", "climb"}
    ws, n = vocabulary_bound(clauses, set(FACTS))
    assert n == 3 and "teh" not in ws  # a typo is never usable
    assert {"and", "then", "left", "right", "kitchen", "door", "doorway"} <= base


@pytest.fixture(scope="module")
def r2r_train():
    return read_train(R2R / "R2R_train.json")


@needs_data
def test_house_as_it_is_gives_the_banks_words(r2r_train):
    bank = load_bank()
    ws, usable = vocabulary_bound(bank_clauses(r2r_train), set())
    assert usable == bank["usable_clauses"]
    literal = {w for t in bank["templates"] for tok in t["text"].split() if not tok.startswith("{")
               for w in _WORD.findall(tok)}
    assert ws == literal | filler_words()
    said = set()
    for split in ("train", "val_seen", "val_unseen"):
        with gzip.open(WORLD / split / f"{split}.json.gz", "rt") as fh:
            said |= {w for e in json.load(fh)["episodes"]
                     for w in _WORD.findall(e["instruction"]["instruction_text"].lower())}
    assert said <= ws and len(said) >= 300  # the bound holds for what the speaker wrote


@needs_data
def test_every_fact_stays_under_a_thousand_words(r2r_train):
    rows = bound_table(r2r_train)
    assert [r["added"] for r in rows] == [None, *FACTS]
    assert all(a["distinct_words"] < b["distinct_words"] and a["usable_clauses"] < b["usable_clauses"]
               for a, b in pairwise(rows))
    assert rows[0]["distinct_words"] < 400 and rows[-1]["distinct_words"] < 1000
    assert rows[-1]["ceiling"] < 1000  # R2R train itself has fewer than 1,000 words seen 5 times
