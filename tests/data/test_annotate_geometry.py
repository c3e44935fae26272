"""Headings, edge cases, composites, segmentation and prompt of the annotation pipeline (paper §III-A)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from etp_rl.data.annotate import (
    AnnotationParseError,
    arrow_columns,
    assemble_instructions,
    build_prompt,
    make_composites,
    parse_answer,
    prepend_turn_around,
    split_schemes,
    trajectory_headings,
    yaw_towards,
)

D = np.degrees


def test_yaw_towards_habitat_convention():
    o = np.zeros(3)
    assert D(yaw_towards(o, [0, 0, -1])) == pytest.approx(0)  # yaw 0 faces -z
    assert D(yaw_towards(o, [-1, 0, 0])) == pytest.approx(90)  # CCW: -x is to the left
    assert D(yaw_towards(o, [1, 0, 0])) == pytest.approx(-90)


def test_headings_follow_arrival_direction():
    p = np.array([[0, 0, 0], [0, 0, -2], [-2, 0, -2], [-2, 0, -4]], float)
    h = trajectory_headings(p, start_yaw=0.0)
    assert D(h.yaws) == pytest.approx([0, 0, 90, 0])
    assert D(h.rel_next) == pytest.approx([0, 90, -90])  # straight, left, right
    assert not h.turn_around and h.keep


def test_backward_first_move_reorients_v0():
    p = np.array([[0, 0, 0], [0, 0, 2], [2, 0, 2]], float)  # v1 straight behind yaw 0
    h = trajectory_headings(p, start_yaw=0.0)
    assert h.turn_around and h.keep
    assert abs(D(h.yaws[0])) == pytest.approx(180)
    assert h.rel_next[0] == 0.0
    # a start heading that already sees v1 inside the composite (130° to the left) is not a turn-around
    h2 = trajectory_headings(p, start_yaw=np.radians(180 - 130))
    assert not h2.turn_around and D(h2.rel_next[0]) == pytest.approx(130)


def test_arrow_outside_later_drops_trajectory():
    p = np.array([[0, 0, 0], [0, 0, -2], [0, 0, 0]], float)  # goes back at v1
    h = trajectory_headings(p, 0.0)
    assert not h.keep and h.arrow_out_of_view == (1,)
    for ang, keep in ((134, True), (136, False), (-134, True), (-136, False)):
        a = np.radians(ang)
        q = np.array([[0, 0, 0], [0, 0, -2], [-np.sin(a), 0, -2 - np.cos(a)]])
        assert trajectory_headings(q, 0.0).keep is keep, ang


def test_arrow_columns_pinhole():
    w = 100
    cols = arrow_columns(np.radians([90, 45.0001, 0, -44.9999, -90, 30, 135, -135]), w)
    assert cols[:5] == pytest.approx([50, 100, 150, 200, 250], abs=1e-2)
    assert cols[5] == pytest.approx(150 - 50 * np.tan(np.radians(30)))  # pinhole, not linear in angle
    assert cols[6] == pytest.approx(0, abs=1e-6) and cols[7] == pytest.approx(300, abs=1e-6)
    assert np.isnan(arrow_columns(np.array([np.nan]), w)[0])


def test_composite_layout_and_arrow():
    n, h, w = 3, 48, 40
    views = np.zeros((n, 12, 3, h, w), np.uint8)
    views[:, :, 1] = (np.arange(12) * 20)[None, :, None, None]  # green channel tags the panorama view
    rel = np.radians([90.0, -20.0, np.nan])
    comp = make_composites(views, rel)
    assert comp.shape == (n, h, 3 * w, 3) and comp.dtype == np.uint8
    top = comp[:, 2]  # top row: no arrow there
    assert (top[:, :w, 1] == 60).all() and (top[:, w : 2 * w, 1] == 0).all() and (top[:, 2 * w :, 1] == 180).all()
    red = (comp[..., 0] == 255) & (comp[..., 1] == 0)
    assert red[0].sum() > 20 and red[1].sum() > 20 and red[2].sum() == 0  # last viewpoint: no arrow
    for i in range(2):  # the arrow's tip (topmost red pixels) sits at the projected column
        rows = np.nonzero(red[i].any(1))[0]
        tip_cols = np.nonzero(red[i, rows[0]])[0]
        assert abs(tip_cols.mean() - arrow_columns(rel[i : i + 1], w)[0]) < 3
    three = make_composites(views[:, [3, 0, 9]], rel)  # V=3 input = already left, front, right
    assert np.array_equal(three, comp)


@pytest.mark.parametrize("n", [2, 3, 4, 7, 12])
def test_split_schemes_invariants(n):
    rng = np.random.default_rng(n)
    for _ in range(20):
        schemes = split_schemes(n, rng)
        assert [len(s.subtasks) for s in schemes] == [min(k, n - 1) for k in (1, 2, 3)]
        for s in schemes:
            assert s.subtasks[0].start == 0 and s.subtasks[-1].end == n - 1
            for a, b in zip(s.subtasks, s.subtasks[1:]):
                assert a.end == b.start and a.end > a.start
    a = split_schemes(9, np.random.default_rng(5))
    assert a == split_schemes(9, np.random.default_rng(5))
    cuts = {split_schemes(9, np.random.default_rng(s))[2].cuts for s in range(30)}
    assert len(cuts) > 5  # random cut points
    with pytest.raises(ValueError):
        split_schemes(1, rng)


def _answer(schemes, bad=None):
    return {k: [[f"{k}{i} one", f"{k}{i} two"] for i in range(len(s.subtasks))] for k, s in zip("ABC", schemes)}


def test_prompt_and_parse_round_trip():
    schemes = split_schemes(6, np.random.default_rng(0))
    p = build_prompt(6, schemes)
    assert "10-25 words" in p and "Image 5" in p and "example" not in p.lower()  # no few-shot examples
    for k, s in zip("ABC", schemes):
        assert f"Scheme {k} ({len(s.subtasks)} sub-task" in p
        for i, t in enumerate(s.subtasks):
            assert f"{k}{i + 1} = images {t.start}-{t.end}" in p
    parsed = parse_answer("```json\n" + json.dumps(_answer(schemes)) + "\n```", schemes)
    six = assemble_instructions(parsed)
    assert len(six) == 6 and len(set(six)) == 6
    assert six[0] == "A0 one." and six[5] == "C0 two. C1 two. C2 two."
    assert parse_answer("Sure! " + json.dumps(_answer(schemes)) + " Done.", schemes) == parsed


@pytest.mark.parametrize(
    "mutate",
    [
        lambda a: "no json here",
        lambda a: json.dumps([1, 2]),
        lambda a: json.dumps({k: v for k, v in a.items() if k != "B"}),
        lambda a: json.dumps({**a, "C": a["C"][:1]}),
        lambda a: json.dumps({**a, "A": [["only one"]]}),
        lambda a: json.dumps({**a, "A": [["", "x"]]}),
        lambda a: "",
    ],
)
def test_parse_failures_raise_parse_error(mutate):
    schemes = split_schemes(6, np.random.default_rng(0))
    with pytest.raises(AnnotationParseError):
        parse_answer(mutate(_answer(schemes)), schemes)


def test_turn_around_prefix():
    assert prepend_turn_around("Walk past the sofa.") == "Turn around, walk past the sofa."
    assert prepend_turn_around("TV room is ahead.") == "Turn around, TV room is ahead."


if __name__ == "__main__":
    pytest.main([__file__])
