"""The R2R clause bank: templates and slots of known clauses, unusable reasons, reproducibility from the real
R2R train file and no R2R val/test text in it."""

import json
import re

import pytest

from etp_rl.data.speakers.clause_bank import (
    BANK_PATH,
    clause_type,
    dangling_pronoun,
    dir_role,
    load_bank,
    mine_bank,
    split_clauses,
    template_of,
)
from etp_rl.data.speakers.r2r_words import words
from etp_rl.paths import data_root

R2R = data_root() / "r2r"
needs_data = pytest.mark.skipif(not (R2R / "R2R_train.json").exists(), reason="no R2R data folder (<data root>/r2r, docs/data.md)")


def test_split_clauses():
    text = "Walk out of the bedroom and turn left. Go down the hallway, then stop by the red couch!"
    assert split_clauses(text) == ["walk out of the bedroom", "turn left", "go down the hallway",
                                   "stop by the red couch"]


@pytest.mark.parametrize("clause,template,kind", [
    ("walk past the red couch on your left", "walk past the {COLOUR} {OBJ} on your {DIR}", "pass"),
    ("exit the dining room", "exit the {ROOM}", "exit"),
    ("turn right into the kitchen", "turn {DIR} into the {ROOM}", "enter"),
    ("go through the doorway", "go through the {DOOR}", "door"),
    ("stop next to the kitchen table", "stop next to the {OBJ}", "stop"),
    ("walk past the chairs", "walk past the {OBJS}", "pass"),
    ("stop right there", "stop right there", "stop"),  # adverbial "right" stays a word
])
def test_templates_of_known_clauses(clause, template, kind):
    toks, reason = template_of(clause)
    assert " ".join(toks) == template and reason is None
    assert clause_type(toks, first=False) == kind


@pytest.mark.parametrize("clause,reason", [
    ("walk up the stairs", "stairs"), ("go out to the patio", "outdoors"), ("take the second door", "ordinal"),
    ("walk three steps forward", "count"), ("walk past the statue", "house has not"),
])
def test_unusable_clauses_say_why(clause, reason):
    assert reason in template_of(clause)[1]


def test_dir_roles():
    assert dir_role(["turn", "{DIR}", "into", "the", "{ROOM}"]) == "turn"
    assert dir_role(["walk", "past", "the", "{OBJ}", "on", "your", "{DIR}"]) == "side"
    assert dir_role(["go", "through", "the", "{DIR}", "{DOOR}"]) == "other"
    assert dir_role(["walk", "forward"]) is None


@pytest.mark.parametrize("clause,dangling", [
    ("walk up them", True), ("stop when you reach it", True), ("exit it", True),
    ("enter the {DOOR} after them", True),  # "them" are not the door
    ("walk past the {OBJS} and stop next to them", False), ("pass the {OBJ} and turn {DIR} after it", False),
    ("make it to the {ROOM}", False), ("walk until it opens up to the {ROOM}", False), ("stop", False),
])
def test_dangling_pronouns(clause, dangling):
    assert dangling_pronoun(clause.split()) is dangling


def test_reads_train_only(tmp_path):
    p = tmp_path / "R2R_val_unseen.json"
    p.write_text("[]")
    with pytest.raises(ValueError, match="train only"):
        mine_bank(p)


def test_committed_bank_is_consistent():
    bank = load_bank()
    assert bank["usable_clauses"] == sum(t["count"] for t in bank["templates"])
    assert bank["clauses"] == bank["usable_clauses"] + sum(bank["unusable_by_reason"].values())
    assert not any("stair" in t["text"] for t in bank["templates"])
    kinds = {t["type"] for t in bank["templates"]}
    assert {"start", "exit", "enter", "pass", "door", "stop", "turn", "walk"} <= kinds


@needs_data
def test_bank_reproduces_from_r2r_train():
    assert mine_bank(R2R / "R2R_train.json") == load_bank(BANK_PATH)


@needs_data
def test_bank_holds_no_val_or_test_text():
    other = [t for s in ("val_seen", "val_unseen", "test") for e in json.loads((R2R / f"R2R_{s}.json").read_text())
             for t in e["instructions"]]
    whole = {" ".join(words(t)) for t in other}
    n = 12
    grams = {" ".join(w[i:i + n]) for w in map(words, other) for i in range(len(w) - n + 1)}
    for t in load_bank()["templates"]:
        assert t["text"] not in whole, t
        for run in re.split(r"\{[A-Z]+\}", t["text"]):
            w = run.split()
            assert not any(" ".join(w[i:i + n]) in grams for i in range(len(w) - n + 1)), t
