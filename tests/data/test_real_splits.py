"""Every real R2R-CE and discrete R2R split loads with the counts of ``docs/data.md``.

Skipped (with the reason) where the data folder is absent. Each split is loaded once per module.
"""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import pytest

from etp_rl.data import (
    R2R_CE_DIRNAME,
    EpisodeFile,
    R2RPath,
    load_episodes,
    load_r2r_split,
    load_split,
    save_episodes,
)
from etp_rl.paths import data_root

ROOT = data_root()
R2R_CE = ROOT / "r2r_ce"
R2R = ROOT / "r2r"
pytestmark = [
    pytest.mark.data,
    pytest.mark.skipif(
        not (R2R_CE / R2R_CE_DIRNAME).is_dir() or not R2R.is_dir(),
        reason=f"real data absent: need {R2R_CE}/{R2R_CE_DIRNAME} and {R2R} (set $ETP_RL_DATA_ROOT; "
        "see docs/data.md for the sources)",
    ),
]
SPLITS = ("train", "val_seen", "val_unseen", "test")

# docs/data.md "Counts": episodes, trajectories, scenes, GT entries (None = file absent)
R2R_CE_COUNTS = {
    "train": (10819, 3603, 61, None),
    "val_seen": (778, 259, 53, 778),
    "val_unseen": (1839, 613, 11, 1839),
    "test": (3408, 1136, 18, None),
}
# paths, instructions, scans, distinct viewpoints on paths
R2R_COUNTS = {
    "train": (4675, 14039, 61, 5626),
    "val_seen": (340, 1021, 56, 1560),
    "val_unseen": (783, 2349, 11, 749),
    "test": (1391, 4173, 18, 908),
}


@pytest.fixture(scope="module")
def ce() -> dict[str, EpisodeFile]:
    return {s: load_split(R2R_CE, s) for s in SPLITS}


@pytest.fixture(scope="module")
def r2r() -> dict[str, list[R2RPath]]:
    return {s: load_r2r_split(R2R, s) for s in SPLITS}


@pytest.mark.parametrize("split", SPLITS)
def test_r2r_ce_counts(ce: dict[str, EpisodeFile], split: str) -> None:
    ef = ce[split]
    n_ep, n_traj, n_scenes, n_gt = R2R_CE_COUNTS[split]
    assert len(ef.episodes) == n_ep
    assert len({e.trajectory_id for e in ef.episodes}) == n_traj
    assert len({e.scan for e in ef.episodes}) == n_scenes
    assert (None if ef.gt is None else len(ef.gt)) == n_gt
    assert ef.split == split and ef.instruction_vocab["num_vocab"] == 2504
    assert all(type(e.episode_id) is int and type(e.trajectory_id) is int for e in ef.episodes)
    assert all(len(e.instruction.instruction_tokens) == 200 for e in ef.episodes)


def test_r2r_ce_test_split_has_no_goals(ce: dict[str, EpisodeFile]) -> None:
    assert all(e.goals is None and e.reference_path is None and e.info is None for e in ce["test"].episodes)
    for s in ("train", "val_seen", "val_unseen"):
        eps = ce[s].episodes
        assert all(len(e.goals) == 1 and e.goals[0].radius == 3.0 for e in eps)
        assert all(e.reference_path[0] == e.start_position and e.reference_path[-1] == e.goals[0].position for e in eps)
        assert all(e.info["geodesic_distance"] > 0 for e in eps)


def test_vocab_identical_across_splits(ce: dict[str, EpisodeFile]) -> None:
    v = ce["train"].instruction_vocab
    assert v["PAD_INDEX"] == 0 and v["UNK_INDEX"] == 1 and len(v["word_list"]) == 2504
    assert all(ce[s].instruction_vocab == v for s in SPLITS)


def test_gt_matches_episodes(ce: dict[str, EpisodeFile]) -> None:
    for s in ("val_seen", "val_unseen"):
        ef = ce[s]
        for e in ef.episodes:
            g = ef.gt[str(e.episode_id)]
            assert g.locations[0] == e.start_position and g.actions[-1] == 0 and g.actions.count(0) == 1


@pytest.mark.parametrize("split", SPLITS)
def test_r2r_counts(r2r: dict[str, list[R2RPath]], split: str) -> None:
    paths = r2r[split]
    n_paths, n_instr, n_scans, n_vps = R2R_COUNTS[split]
    assert len(paths) == n_paths
    assert sum(len(p.instructions) for p in paths) == n_instr
    assert len({p.scan for p in paths}) == n_scans
    assert len({v for p in paths for v in p.path}) == n_vps
    if split == "test":
        assert all(len(p.path) == 1 and p.distance is None for p in paths)
    else:
        assert all(4 <= len(p.path) <= 7 and p.distance > 0 for p in paths)


def test_r2r_ce_trajectories_are_r2r_paths(ce: dict[str, EpisodeFile], r2r: dict[str, list[R2RPath]]) -> None:
    for s in SPLITS:
        by_id = {p.path_id: p for p in r2r[s]}
        for e in ce[s].episodes:
            p = by_id[e.trajectory_id]
            assert p.scan == e.scan and e.instruction.instruction_text in p.instructions
        if s != "val_seen":
            assert {e.scan for e in ce[s].episodes} == {p.scan for p in r2r[s]}


def test_real_file_round_trip_is_exact(ce: dict[str, EpisodeFile], tmp_path: Path) -> None:
    ef = ce["val_seen"]
    out = save_episodes(tmp_path / "val_seen.json.gz", ef.episodes, ef.instruction_vocab)
    again = load_episodes(out)
    assert again.episodes == ef.episodes and again.instruction_vocab == ef.instruction_vocab
    assert json.loads(gzip.decompress(out.read_bytes())) == json.loads(gzip.decompress(ef.path.read_bytes()))


if __name__ == "__main__":
    pytest.main([__file__])
