"""``stages.reinstruct`` on the real house world: same paths, new speaker texts, counted hallucinations."""

from __future__ import annotations

import json

import pytest

from etp_rl.paths import envs_root

TRAIN = envs_root() / "house_default" / "r2r" / "train" / "train.json.gz"
pytestmark = pytest.mark.skipif(not TRAIN.is_file(), reason="run python -m etp_rl.sim.house.world_generator first")


@pytest.fixture(scope="module")
def world():
    from etp_rl.data.vlnce_files import load_episodes
    from etp_rl.sim.house import HouseSim

    return HouseSim("house_default"), load_episodes(TRAIN).episodes[:6]


def test_same_paths_new_texts_and_deterministic(world):
    from etp_rl.data.speakers import HallucinationConfig
    from etp_rl.stages.reinstruct import make_speaker, reinstruct

    sim, eps = world
    sp = make_speaker("hallucinating", 0, HallucinationConfig(1.0, 1.0, 1.0))
    new, tot = reinstruct(eps, sim, sp, seed=3)
    again, _ = reinstruct(eps, sim, make_speaker("hallucinating", 0, HallucinationConfig(1.0, 1.0, 1.0)), seed=3)
    assert [e.instruction.instruction_text for e in new] == [e.instruction.instruction_text for e in again]
    for a, b in zip(eps, new):
        assert (a.reference_path, a.start_position, a.start_rotation, a.goals, a.trajectory_id) == \
               (b.reference_path, b.start_position, b.start_rotation, b.goals, b.trajectory_id)
        assert b.task_id == 3 and b.instruction.instruction_text != a.instruction.instruction_text
    # rate 1: every landmark / turn / room mention is wrong
    assert tot["landmarks"] > 0 and tot["landmarks_wrong"] == tot["landmarks"]
    assert tot["turns_wrong"] == tot["turns"] and tot["rooms_wrong"] == tot["rooms"]
    clean, tot0 = reinstruct(eps, sim, make_speaker("hallucinating", 0, HallucinationConfig(0.0, 0.0, 0.0)))
    assert tot0["landmarks_wrong"] == tot0["turns_wrong"] == tot0["rooms_wrong"] == 0


def test_cli_writes_file_and_stats(tmp_path):
    from etp_rl.data.vlnce_files import load_episodes
    from etp_rl.stages.reinstruct import main

    out = tmp_path / "p.json.gz"
    st = main(["--episodes", str(TRAIN), "--out", str(out), "--skip", "2", "--limit", "3", "--speaker", "concise"])
    eps = load_episodes(out).episodes
    src = load_episodes(TRAIN).episodes[2:5]
    assert st["episodes"] == 3 and [e.episode_id for e in eps] == [e.episode_id for e in src]
    assert all(e.task_id == 1 for e in eps)
    assert json.loads((tmp_path / "p.json.gz.stats.json").read_text())["speaker"] == "concise"
    with pytest.raises(ValueError, match="speaker must be one of"):
        from etp_rl.stages.reinstruct import make_speaker
        make_speaker("prevalent")


def test_clause_speaker_on_the_followed_path_is_faithful_and_playable(tmp_path):
    """``--speaker r2r_clauses --walk gt --with-gt``: R2R-worded texts for the same val_unseen paths, 0 checker
    violations, and a dataset folder that ``load_split`` (``env.dataset=<folder>``) reads with its GT."""
    from etp_rl.data.vlnce_files import load_episodes, load_split
    from etp_rl.stages.reinstruct import main

    src_file = envs_root() / "house_default" / "r2r" / "val_unseen" / "val_unseen.json.gz"
    out = tmp_path / "clauses" / "val_unseen" / "val_unseen.json.gz"
    st = main(["--episodes", str(src_file), "--out", str(out), "--limit", "4", "--speaker", "r2r_clauses",
               "--walk", "gt", "--with-gt"])
    assert st["faithfulness_violations"] == 0 and st["episodes"] == 4
    src = load_episodes(src_file).episodes[:4]
    split = load_split(tmp_path / "clauses", "val_unseen")  # the GT of exactly the 4 episodes
    assert [e.episode_id for e in split.episodes] == [e.episode_id for e in src] and split.gt is not None
    for a, b in zip(src, split.episodes):
        assert (a.reference_path, a.goals) == (b.reference_path, b.goals)
        assert b.instruction.instruction_text != a.instruction.instruction_text
    named = main(["--episodes", str(src_file), "--out", str(tmp_path / "named.json.gz"), "--limit", "4",
                  "--speaker", "r2r_clauses", "--walk", "gt", "--slot-weight", "4"])
    assert named["faithfulness_violations"] == 0 and named["slot_weight"] == 4.0


def test_slot_weight_is_for_the_clause_speaker_only():
    from etp_rl.stages.reinstruct import make_speaker

    with pytest.raises(ValueError, match="r2r_clauses speaker only"):
        make_speaker("concise", slot_weight=4.0)


if __name__ == "__main__":
    pytest.main([__file__])
