"""etp_rl.failures: each episode gets exactly one outcome; shares and transitions on known rows."""

from __future__ import annotations

import json

import pytest

from etp_rl.failures import OUTCOMES, failure_table, main, outcome, outcome_shares, transitions


def _row(eid, success=0.0, oracle=0.0, path=5.0, geo=10.0):
    return {"episode_id": eid, "success": success, "oracle_success": oracle, "path_length": path,
            "geodesic_distance": geo}


def test_each_outcome_by_its_rule():
    assert outcome(_row(0, success=1.0, oracle=1.0)) == "success"
    assert outcome(_row(0, oracle=1.0, path=30.0)) == "missed_stop"
    assert outcome(_row(0, path=4.0, geo=10.0)) == "stopped_early"  # 4 m < 10 m - 3 m: could not have arrived
    assert outcome(_row(0, path=8.0, geo=10.0)) == "never_near"  # walked far enough, went elsewhere
    with pytest.raises(ValueError, match="geodesic_distance"):
        outcome(_row(0, geo=float("nan")))


def test_shares_and_transitions_known_answer(tmp_path):
    before = {0: _row(0, oracle=1.0), 1: _row(1, path=2.0), 2: _row(2, path=20.0), 3: _row(3, success=1, oracle=1)}
    after = {0: _row(0, success=1, oracle=1), 1: _row(1, path=2.0), 2: _row(2, oracle=1.0), 3: _row(3, success=1, oracle=1)}
    assert outcome_shares(list(before.values())) == {k: 0.25 for k in OUTCOMES}
    m = transitions(before, after)
    assert m.sum() == 4 and m[1, 0] == 1 and m[2, 2] == 1 and m[3, 1] == 1 and m[0, 0] == 1
    with pytest.raises(ValueError, match="different episodes"):
        transitions(before, {0: after[0]})
    dirs = {}
    for name, rows in (("a", before), ("b", after)):
        d = tmp_path / name
        d.mkdir()
        (d / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows.values()))
        dirs[name] = [d]
    table = failure_table(dirs)
    assert "| b | 0.500 | 0.250 | 0.250 | 0.000 | 4 × 1 |" in table
    assert "| missed_stop | 1 | 0 | 0 | 0 |" in table
    assert main(["--runs", f"a={dirs['a'][0]}", f"b={tmp_path / 'missing'}"]) == 2
