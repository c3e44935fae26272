"""``turn_class``: the bins next to their edges (degrees, through radians), both sides, and the sided binning of
the viewpoint speakers."""

from __future__ import annotations

import math

import pytest

from etp_rl.data.turns import TURN_CLASSES, turn_class


@pytest.mark.parametrize("deg,cls,sided", [
    (0.0, "straight", "straight"), (19.9, "straight", "straight"), (20.001, "slight_left", "slight_left"),
    (-59.9, "slight_right", "slight_right"), (60.001, "left", "left"), (-124.9, "right", "right"),
    (125.001, "sharp_left", "sharp_left"), (-159.9, "sharp_right", "sharp_right"), (160.001, "around", "sharp_left"),
    (-170.0, "around", "sharp_right"), (180.0, "around", "sharp_left"),
])
def test_turn_class_bins(deg, cls, sided):
    assert turn_class(math.radians(deg)) == cls
    assert turn_class(math.radians(deg), around=False) == sided
    assert {cls, sided} <= set(TURN_CLASSES)


def test_every_speaker_and_annotator_uses_the_one_function():
    """No second binning: the annotator and both viewpoint speakers call ``data.turns.turn_class``."""
    import etp_rl.data.annotate.local as local
    import etp_rl.data.speakers.description as description
    import etp_rl.data.speakers.hallucinating as hallucinating
    import etp_rl.data.speakers.rxr_like as rxr_like

    for mod in (local, description, hallucinating, rxr_like):
        assert mod.turn_class is turn_class, mod.__name__
    assert set(local._TURN) == set(TURN_CLASSES)  # the annotator has words for every class, "around" included
