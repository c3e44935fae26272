"""trace.jsonl: one record per episode, consistent with episodes.jsonl and with the env's geometry."""

from __future__ import annotations

import math

import pytest

from etp_rl.runtime import read_jsonl


def test_trace_matches_episodes_and_geometry(eval_runs):
    run = eval_runs[0]
    rows = {r["episode_id"]: r for r in read_jsonl(run / "episodes.jsonl")}
    traces = {t["episode_id"]: t for t in read_jsonl(run / "trace.jsonl")}
    assert traces.keys() == rows.keys() and len(rows) == 8
    moved = 0
    for eid, t in traces.items():
        r = rows[eid]
        assert len(t["steps"]) == r["num_steps"]
        # the recorded distances: start = D0 (the geodesic start distance), last path point = NE
        assert t["path"][0][3] == pytest.approx(t["start_distance"], abs=0.02)
        assert t["path"][-1][3] == pytest.approx(r["distance_to_goal"], abs=0.02)
        assert min(p[3] for p in t["path"]) == pytest.approx(r["oracle_navigation_error"], abs=0.02)
        assert t["steps"][0]["pos"] == pytest.approx(t["path"][0][:3], abs=0.01)
        assert t["steps"][-1]["action"] == 0  # every episode ends with STOP (chosen or forced)
        for k, s in enumerate(t["steps"]):
            # STOP + every legal ghost: the policy's probabilities over the legal actions sum to 1
            assert s["p_stop"] + sum(c[3] for c in s["cands"]) == pytest.approx(1.0, abs=0.01)
            assert 0 <= s["action"] <= len(s["cands"]) and 0 <= s["expert"] <= len(s["cands"])
            if s["action"] > 0 and 0 < k < len(t["steps"]) - 1:
                # a chosen ghost's world position (recovered through the heading; from step 2 on the heading
                # comes from the other visited nodes only) is where the agent went
                c = s["cands"][s["action"] - 1]
                nxt = t["steps"][k + 1]["pos"]
                assert math.hypot(c[0] - nxt[0], c[1] - nxt[2]) < 0.5  # the controller stops a step off
                moved += 1
    assert moved > 0


def test_resumed_evaluation_appends_to_the_trace(tmp_path, monkeypatch):
    from _box_world import box_cfg

    from etp_rl.report import TraceWriter
    from etp_rl.train import run_stage

    args = ("eval.policy=expert", "eval.num_envs=4", "eval.split=val_unseen", "eval.report=false")
    orig, written = TraceWriter.__call__, []

    def dies_at_the_4th(self, row, traj, env):  # killed before the 4th episode is written anywhere
        if len(written) == 3:
            raise KeyboardInterrupt
        written.append(row["episode_id"])
        orig(self, row, traj, env)

    with monkeypatch.context() as m:
        m.setattr(TraceWriter, "__call__", dies_at_the_4th)
        with pytest.raises(KeyboardInterrupt):
            run_stage(box_cfg("eval", tmp_path, *args))
    assert [t["episode_id"] for t in read_jsonl(tmp_path / "trace.jsonl")] == written
    run_stage(box_cfg("eval", tmp_path, *args, "resume=true"))
    traces = read_jsonl(tmp_path / "trace.jsonl")
    assert sorted(t["episode_id"] for t in traces) == sorted(r["episode_id"]
                                                             for r in read_jsonl(tmp_path / "episodes.jsonl"))
    assert len(traces) == 8
    assert all(t["steps"][0]["p_stop"] is None for t in traces)  # the expert writes no logits
    run_stage(box_cfg("eval", tmp_path, *args))  # a fresh (not resumed) evaluation starts a new trace
    assert len(read_jsonl(tmp_path / "trace.jsonl")) == 8
