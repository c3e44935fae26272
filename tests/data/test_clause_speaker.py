"""The clause speaker says only what is true of the path (faithfulness checker, 0 violations), the checker
catches each kind of false word, and the speaker's output looks like R2R (length, vocabulary, no copies)."""

import json

import numpy as np
import pytest

from etp_rl.data.speakers import ClauseSpeaker, LandmarkMention, PathDescription, PathSegment
from etp_rl.data.speakers.clause_speaker import object_words, room_words
from etp_rl.data.speakers.faithfulness import check_instruction, count_violations
from etp_rl.data.speakers.r2r_words import turns_around, words
from etp_rl.paths import data_root

_CATS = (("couch", "green", "living room"), ("bed", "blue", "bedroom"), ("sink", "white", "kitchen"),
         ("table", "brown", "hallway"), ("lamp", "black", "bedroom"), ("chair", "brown", "dining room"),
         ("rug", "red", "hallway"), ("window", None, "bedroom"), ("kitchen island", "grey", "kitchen"))
_ROOMS = ("hallway", "bedroom", "kitchen", "living room", "dining room", "bathroom", "office")
_TURNS = ("straight", "left", "right", "slight_left", "slight_right", "sharp_left", "around")


def _random_desc(rng: np.random.Generator) -> PathDescription:
    n = int(rng.integers(1, 5))
    segs = []
    for k in range(n):
        room = _ROOMS[int(rng.integers(len(_ROOMS)))]
        lms = tuple(LandmarkMention(c, col, ("left", "right", "front")[int(rng.integers(3))], 2.0, r)
                    for c, col, r in (_CATS[int(i)] for i in rng.choice(len(_CATS), int(rng.integers(0, 3)),
                                                                          replace=False)))
        door = bool(rng.random() < 0.5) and k > 0
        segs.append(PathSegment(room, _TURNS[int(rng.integers(len(_TURNS)))], 0.0, 3.0, door, lms,
                                k > 0 and not door and bool(rng.random() < 0.5)))
    stop = None if rng.random() < 0.2 else LandmarkMention("bed", "white", "front", 1.0, segs[-1].room)
    return PathDescription(tuple(segs), segs[0].turn, stop, segs[-1].room, 9.0)


def test_speaker_is_faithful_on_random_paths():
    sp = ClauseSpeaker(seed=3)
    rng = np.random.default_rng(0)
    lens = []
    for _ in range(1000):
        d = _random_desc(rng)
        text = sp.speak(d, rng)
        assert check_instruction(text, d) == [], (text, d)
        lens.append(len(words(text)))
    assert 20 <= np.mean(lens) <= 35 and np.mean([20 <= x <= 35 for x in lens]) > 0.8


def test_slot_weight_names_the_goal_room_more_and_stays_faithful():
    from etp_rl.data.language_stats import goal_room_named

    def speak(slot_weight):
        sp, rng = ClauseSpeaker(seed=3, slot_weight=slot_weight), np.random.default_rng(0)
        descs = [_random_desc(rng) for _ in range(300)]
        texts = [sp.speak(d, np.random.default_rng(i)) for i, d in enumerate(descs)]
        assert count_violations(texts, descs) == 0
        return goal_room_named(zip(texts, (d.goal_room for d in descs), strict=True)), texts

    (as_mined, texts), (named, _) = speak(1.0), speak(4.0)
    assert texts == speak(1)[1]  # 1 draws the templates as mined
    assert as_mined < 0.85 and named > as_mined + 0.1, (as_mined, named)
    with pytest.raises(ValueError, match="must be > 0"):
        ClauseSpeaker(slot_weight=0)


def test_room_and_object_words_never_join_into_another_object():
    """"Stop at the {ROOM} {OBJ}" with a chair in the office would say "office chair" (another object, for the
    checker and a reader); the speaker draws such a fill again."""
    joined = 0
    for cat, room in (("chair", "office"), ("table", "dining room")):
        stop = LandmarkMention(cat, "brown", "front", 1.0, room)
        d = PathDescription((PathSegment("hallway", "straight", 0.0, 4.0, False),
                             PathSegment(room, "left", 1.6, 3.0, True)), "straight", stop, room, 7.0)
        sp = ClauseSpeaker(seed=0, slot_weight=4.0)
        for i in range(400):
            text = sp.speak(d, np.random.default_rng(i))
            assert check_instruction(text, d) == [], text
            joined += f"the {room} {cat}" in text.lower()
    assert joined == 0


def test_speaker_says_no_dangling_pronoun_unless_asked():
    """"Walk up them" stood for stairs named in a clause the bank left out; only ``dangling_pronouns=True`` (the
    house_r2rlang world's manifest) draws such templates."""
    from etp_rl.data.speakers.clause_bank import dangling_pronoun, split_clauses
    from etp_rl.data.speakers.r2r_words import DOOR_WORDS, OBJECT_PHRASES, ROOM_PHRASES, match_phrases

    def unbound(clause):  # a dangling "it" / "them" in a clause that names no room, object or door at all
        toks = words(clause)
        return dangling_pronoun(toks) and not any(match_phrases(toks, t) for t in (OBJECT_PHRASES, ROOM_PHRASES,
                                                                                  DOOR_WORDS))

    def dangling(**kw):
        sp, rng = ClauseSpeaker(seed=3, **kw), np.random.default_rng(0)
        texts = [sp.speak(_random_desc(rng), rng) for _ in range(300)]
        return sum(any(unbound(c) for c in split_clauses(t)) for t in texts)

    assert dangling() == 0 and dangling(dangling_pronouns=True) > 10


def test_speaker_is_deterministic():
    d = _random_desc(np.random.default_rng(1))
    a = ClauseSpeaker(seed=5).speak(d, np.random.default_rng(9))
    assert a == ClauseSpeaker(seed=5).speak(d, np.random.default_rng(9))
    assert ClauseSpeaker(seed=5).speak(d) == ClauseSpeaker(seed=5).speak(d)


_SOFA = LandmarkMention("couch", "green", "left", 1.0, "living room")
_DESC = PathDescription((PathSegment("bedroom", "left", 1.6, 2.0, False),
                         PathSegment("hallway", "left", 1.6, 4.0, True, (_SOFA,)),
                         PathSegment("living room", "straight", 0.0, 3.0, False, (), True)), "left",
                        LandmarkMention("piano", "black", "front", 1.0, "living room"), "living room", 9.0)


@pytest.mark.parametrize("text,bad", [
    ("Turn left and walk out of the bedroom. Walk past the green couch on your left. Stop by the black piano.", 0),
    ("Turn right and walk out of the bedroom.", 1),  # no right turn
    ("Walk out of the kitchen.", 1),  # not on the path
    ("Walk out of the living room and stop.", 1),  # the goal room is never left
    ("Walk past the red couch.", 1),  # wrong colour
    ("Walk past the green couch on your right.", 1),  # wrong side
    ("Walk past the bed.", 1),  # not seen
    ("Walk past the couches.", 1),  # only one
    ("Stop by the green couch.", 1),  # not the stop landmark
    ("Go up the stairs.", 1), ("Take the second door.", 1), ("Walk past the white door.", 1),
    ("Turn around.", 1), ("Go through the doorway.", 0), ("Stop right there.", 0),
    ("Turn of around.", 1), ("Once you exit turn all the way around.", 1),  # turn-arounds with words between
    ("Turn left around the corner.", 0),  # a left turn, not a turn-around
])
def test_checker_catches_each_false_word(text, bad):
    assert len(check_instruction(text, _DESC)) == bad, check_instruction(text, _DESC)


def test_count_violations_sums_over_pairs():
    texts = ["Turn right and walk out of the bedroom.", "Walk past the red couch on your right.", "Stop right there."]
    assert count_violations(texts, [_DESC] * 3) == 1 + 2
    with pytest.raises(ValueError):  # unpaired input is an error, not a silent truncation
        count_violations(texts, [_DESC])


def test_turn_around_phrases():
    toks = "turn of around then turn left around the corner and turn all the way around".split()
    assert [i for i in range(len(toks)) if turns_around(toks, i)] == [2, 14]


def test_door_words_need_crossings():
    d = PathDescription((PathSegment("bedroom", "straight", 0.0, 2.0, False),
                         PathSegment("hallway", "straight", 0.0, 4.0, False)), "straight", None, "hallway", 6.0)
    assert check_instruction("Go through the door.", d) and check_instruction("Go through the archway.", d)


def test_surface_words():
    assert "table" in object_words("dining table") and "sofa" in object_words("couch")
    assert "chairs" in object_words("chair", plural=True) and "hall" in room_words("hallway")
    assert "kitchen island" not in object_words("kitchen island", one_word=True)


@pytest.mark.skipif(not (data_root() / "r2r" / "R2R_train.json").exists(), reason="no R2R data folder (<data root>/r2r, docs/data.md)")
def test_never_copies_an_r2r_instruction():
    data = [t for s in ("train", "val_seen", "val_unseen", "test")
            for e in json.loads((data_root() / "r2r" / f"R2R_{s}.json").read_text()) for t in e["instructions"]]
    r2r = {" ".join(words(t)) for t in data}
    sp = ClauseSpeaker(seed=0)
    rng = np.random.default_rng(2)
    for _ in range(300):
        assert " ".join(words(sp.speak(_random_desc(rng), rng))) not in r2r
