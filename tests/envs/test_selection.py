"""Episode selection is one function for every world, and picks what each world's own selection code picked.

``_old_house`` and ``_old_graph`` are the two selections ``stages.common.build_env`` ran before both worlds went
through ``WORLDS`` + ``select_episodes`` (kept verbatim as the reference). House cases need the generated
house_default episodes (in the repository), graph cases the real R2R-CE / MP3D data (skipped where absent).
"""

from __future__ import annotations

import pytest

from etp_rl.data.vlnce_files import load_split
from etp_rl.envs import make_env, select_episodes, subset_of
from etp_rl.paths import data_root, envs_root

HOUSE = envs_root() / "house_default"
GRAPH_DATA = data_root() / "r2r_ce" / "R2R_VLNCE_v1-3_preprocessed" / "val_unseen" / "val_unseen_gt.json.gz"
needs_house = pytest.mark.skipif(not (HOUSE / "r2r" / "train").is_dir(), reason="house_default episodes absent")
needs_graph = pytest.mark.skipif(not GRAPH_DATA.is_file(), reason=f"real R2R-CE / MP3D data absent under {data_root()}")


def _old_house(episodes, subset, episode_filter, max_episodes):
    eps = [e for e in episodes if subset_of(e.trajectory_id, subset)]
    if episode_filter is not None:
        eps = [e for e in eps if episode_filter(e)]
    if max_episodes > 0:
        eps = eps[:max_episodes]
    return [e.episode_id for e in eps]


def _old_graph(eset, subset, episode_filter, max_episodes):
    keep = [i for i, e in enumerate(eset.episodes) if subset_of(e.trajectory_id, subset)
            and (episode_filter is None or episode_filter(e))]
    if max_episodes > 0:
        keep = keep[:max_episodes]
    return [eset.episodes[i].episode_id for i in keep]


def _odd(e):
    return int(e.episode_id) % 2 == 1


def _early_scan(e):
    return e.scan < "p"


SELECTIONS = [("all", None, -1), ("sft", None, -1), ("rft", None, 7), ("all", _odd, 9), ("sft", _early_scan, 25),
              ("rft", _odd, -1)]


def test_subset_of_splits_trajectories_90_10():
    ids = range(2000)
    rft = [t for t in ids if subset_of(t, "rft")]
    sft = [t for t in ids if subset_of(t, "sft")]
    assert sorted(rft + sft) == list(ids)  # a partition
    assert 0.08 < len(rft) / 2000 < 0.12
    assert rft[:6] == [4, 42, 52, 53, 84, 87]  # sha1 buckets: stable across runs and machines
    assert all(subset_of(t, "all") for t in ids)
    with pytest.raises(ValueError, match="'all', 'sft' or 'rft'"):
        subset_of(1, "train")


def test_select_episodes_errors_name_the_split():
    from _box_sim import box_episodes

    eps = box_episodes(5)
    assert select_episodes(eps) == [0, 1, 2, 3, 4] and select_episodes(eps, max_episodes=2) == [0, 1]
    with pytest.raises(ValueError, match=r"no episodes left in house split 'val' \(5 episodes\).*episode_filter"):
        select_episodes(eps, episode_filter=lambda e: False, what="house split 'val'")
    with pytest.raises(ValueError, match="'all', 'sft' or 'rft'"):
        select_episodes(eps, subset="half")


@pytest.fixture(scope="module")
def house_splits():
    return {(d, s): load_split(HOUSE / d, s, role="guide" if d == "rxr" else None).episodes
            for d, s in (("r2r", "train"), ("r2r", "val_unseen"), ("rxr", "val_seen"))}


@needs_house
def test_house_selection_equals_old(house_splits):
    for (dataset, split), eps in house_splits.items():
        for subset, f, n in SELECTIONS:
            got = select_episodes(eps, subset=subset, episode_filter=f, max_episodes=n)
            assert [eps[i].episode_id for i in got] == _old_house(eps, subset, f, n), (dataset, split, subset, f, n)


@needs_house
def test_house_env_plays_the_selection(house_splits):
    env = make_env({"split": "val_unseen", "num_envs": 2}, subset="sft", episode_filter=_odd, max_episodes=6)
    eps = house_splits[("r2r", "val_unseen")]
    assert [e.episode_id for e in env.episodes.episodes] == _old_house(eps, "sft", _odd, 6)


@pytest.fixture(scope="module")
def graph_split():
    from etp_rl.envs.mp3d_graph import load_graph_split

    return load_graph_split("val_unseen", limit=300)[0]


@needs_graph
def test_graph_selection_equals_old(graph_split):
    eps = graph_split.episodes
    for subset, f, n in SELECTIONS:
        assert [eps[i].episode_id for i in select_episodes(eps, subset=subset, episode_filter=f, max_episodes=n)] \
            == _old_graph(graph_split, subset, f, n), (subset, f, n)


@needs_graph
def test_graph_env_plays_the_selection(graph_split):
    from etp_rl.nav.graph_controller import GraphController
    from etp_rl.sim.mp3d import MP3DGraphSim

    env = make_env({"name": "r2r_graph", "split": "val_unseen", "num_envs": 2, "max_ghosts": 64,
                    "waypoints": {"predictor": "graph_oracle"}, "graph": {"limit": 300}},
                   subset="sft", episode_filter=_early_scan, max_episodes=25)
    assert [e.episode_id for e in env.episodes.episodes] == _old_graph(graph_split, "sft", _early_scan, 25)
    assert isinstance(env.sim, MP3DGraphSim) and isinstance(env.controller, GraphController)
    keep = select_episodes(graph_split.episodes, subset="sft", episode_filter=_early_scan, max_episodes=25)
    ref = graph_split.subset(keep)
    assert env.episodes.ref.equal(ref.ref) and env.episodes.start_yaw.equal(ref.start_yaw)
    assert list(env.sim.scans) == sorted({e.scan for e in ref.episodes})  # the sim holds the selection's scans
    with pytest.raises(TypeError, match="replacement episode records"):
        make_env({"name": "r2r_graph", "split": "val_unseen", "num_envs": 2, "graph": {"limit": 5}},
                 episodes=list(graph_split.episodes[:3]))
