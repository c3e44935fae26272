"""RxR-like and Prevalent-like (hallucinating) speakers: truthfulness, length, configured error rates."""

from __future__ import annotations

import numpy as np
import pytest

from etp_rl.data.annotate import Landmark, ViewpointTruth
from etp_rl.data.annotate.stats import words
from etp_rl.data.speakers.hallucinating import HallucinatingSpeaker, HallucinationConfig
from etp_rl.data.speakers.rxr_like import RxRLikeSpeaker

TRUTH = [ViewpointTruth("hallway", (Landmark("door", "front"), Landmark("couch", "left", "red"))),
         ViewpointTruth("hallway", (Landmark("couch", "left", "red"),)),
         ViewpointTruth("kitchen", (Landmark("table", "front", "brown"), Landmark("chair", "right"))),
         ViewpointTruth("kitchen", (Landmark("sink", "front", distance_m=0.5), Landmark("counter", "left")))]
POS = np.array([[0, 0, 0], [0, 0, -2], [-2, 0, -2], [-4, 0, -2.0]])
REL = [0.0, np.radians(90), 0.0]  # straight, left, straight
OBJECTS = {"door", "table", "bed", "chair", "couch", "sink", "fireplace", "rug", "counter", "desk", "painting",
           "mirror", "window", "plant", "piano", "railing", "oven"}


def test_rxr_like_is_long_and_true():
    sp = RxRLikeSpeaker()
    texts = [sp.speak_facts(TRUTH, REL, POS, np.random.default_rng(s)) for s in range(20)]
    lengths = [len(words(t)) for t in texts]
    assert min(lengths) >= 60  # RxR-style length
    for t in texts:
        w = set(words(t))
        assert "right" not in w or "on your right" in t  # only the chair is "on your right"; no right turn
        assert "turn to your right" not in t.lower() and "turn right" not in t.lower()
        assert w & OBJECTS <= {"door", "couch", "table", "chair", "sink", "counter"}
        assert "kitchen" in w and "sink" in w and "two" in w  # 2 m moves
    assert len(set(texts)) > 1
    with pytest.raises(ValueError):
        sp.speak_facts(TRUTH, REL[:1], POS)


def test_hallucinating_rate_zero_is_true():
    sp = HallucinatingSpeaker(HallucinationConfig(0.0, 0.0, 0.0))
    for s in range(20):
        text, h = sp.speak_facts_with_errors(TRUTH, REL, np.random.default_rng(s))
        w = set(words(text))
        assert h.landmarks_wrong == h.turns_wrong == h.rooms_wrong == 0
        assert "left" in w and "right" not in w
        assert w & OBJECTS <= {"door", "couch", "table", "chair", "sink", "counter"}
        assert len(w) >= 5


def test_hallucinating_rate_one_is_always_wrong():
    sp = HallucinatingSpeaker(HallucinationConfig(1.0, 1.0, 1.0))
    for s in range(20):
        text, h = sp.speak_facts_with_errors(TRUTH, REL, np.random.default_rng(s))
        w = set(words(text))
        assert "right" in w and "left" not in w  # the left turn is flipped
        assert not (w & {"couch", "sink", "table", "door", "counter", "chair"})  # every landmark replaced
        assert "kitchen" not in w and h.rooms_wrong == h.rooms
        assert h.landmarks_wrong == h.landmarks >= 1


@pytest.mark.parametrize("rate", [0.2, 0.5])
def test_hallucinating_empirical_rates_match_config(rate):
    sp = HallucinatingSpeaker(HallucinationConfig(rate, rate, rate))
    rng = np.random.default_rng(0)
    tot = np.zeros(6)
    for _ in range(600):
        h = sp.speak_facts_with_errors(TRUTH, REL, rng)[1]
        tot += [h.landmarks_wrong, h.landmarks, h.turns_wrong, h.turns, h.rooms_wrong, h.rooms]
    for wrong, n in ((0, 1), (2, 3), (4, 5)):
        assert tot[wrong] / tot[n] == pytest.approx(rate, abs=0.06)


def test_speak_from_path_description():
    from etp_rl.data.speakers.description import PathDescription

    desc = PathDescription(segments=(), start_turn="straight", stop_landmark=None, goal_room="kitchen", length_m=6.0,
                           viewpoints=tuple(TRUTH), rel_next=tuple(REL), positions=tuple(map(tuple, POS)))
    rng = np.random.default_rng(3)
    assert RxRLikeSpeaker().speak(desc, rng) == RxRLikeSpeaker().speak_facts(TRUTH, REL, POS, np.random.default_rng(3))
    t, h = HallucinatingSpeaker(HallucinationConfig(0, 0, 0)).speak_with_errors(desc, np.random.default_rng(1))
    assert "kitchen" in t and h.turns == 1
    empty = PathDescription(segments=(), start_turn="straight", stop_landmark=None, goal_room="x", length_m=1.0)
    with pytest.raises(ValueError, match="per-viewpoint"):
        RxRLikeSpeaker().speak(empty)


def test_config_validation():
    with pytest.raises(ValueError, match="landmark_rate"):
        HallucinationConfig(landmark_rate=1.5)


if __name__ == "__main__":
    pytest.main([__file__])
