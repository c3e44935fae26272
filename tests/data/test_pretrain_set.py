"""Multi-source pretraining set: exact mixture, task ids, round trip through shards, streaming sources."""

from __future__ import annotations

import json

import numpy as np
import pytest

from etp_rl.data.episode import Goal, Instruction, VLNEpisode
from etp_rl.data.pretrain import (
    PretrainRecord,
    PretrainSet,
    PretrainSetConfig,
    SourceSpec,
    build_pretrain_set,
    episode_records,
    mixture_counts,
    sources_from_config,
)


def synth(name, n, task=1, seed=0):
    """A re-iterable synthetic source of ``n`` records (ids encode source and index)."""

    def gen():
        rng = np.random.default_rng(seed)
        for i in range(n):
            k = int(rng.integers(2, 8))
            yield PretrainRecord(
                traj_id=f"{name}-{i}", scene_id=f"house_{i % 3}", task_id=9, source="x",
                instruction=f"{name} instruction {i} é", tokens=np.array([101, *rng.integers(1000, 30000, k), 102]),
                path=rng.normal(size=(k, 3)).astype(np.float32), start_yaw=float(i),
                nodes=np.arange(k, dtype=np.int32) if i % 2 else None)

    return gen


def test_mixture_counts_exact():
    assert mixture_counts([1, 1, 1], 10) == [4, 3, 3]
    assert mixture_counts([0.5, 0.25, 0.25], 1000) == [500, 250, 250]
    assert sum(mixture_counts([0.3, 0.7, 0.11], 12345)) == 12345
    for bad in ([], [-1, 2], [0, 0]):
        with pytest.raises(ValueError):
            mixture_counts(bad, 10)


def test_build_and_read_round_trip(tmp_path):
    srcs = [SourceSpec("r2r", 1, 2.0, synth("r2r", 40)), SourceSpec("gemini", 3, 1.0, synth("gem", 30, seed=1)),
            SourceSpec("rxr", 2, 1.0, synth("rxr", 10, seed=2))]
    man = build_pretrain_set(srcs, tmp_path / "set", total=100, shard_size=32, seed=0)
    assert [s["count"] for s in man["sources"]] == [50, 25, 25] and len(man["shards"]) == 4
    ds = PretrainSet(tmp_path / "set")
    assert len(ds) == 100 and ds.sources == ["r2r", "gemini", "rxr"]
    recs = list(ds)
    by_src = {s: [r for r in recs if r.source == s] for s in ds.sources}
    assert {s: len(v) for s, v in by_src.items()} == {"r2r": 50, "gemini": 25, "rxr": 25}
    assert {r.task_id for r in by_src["r2r"]} == {1} and {r.task_id for r in by_src["gemini"]} == {3}
    assert {r.task_id for r in by_src["rxr"]} == {2}
    assert np.bincount(ds.task_ids(), minlength=4).tolist() == [0, 50, 25, 25]
    # streams consumed in order; rxr (10 records) cycled to fill 25
    assert [r.traj_id for r in by_src["r2r"]] == [f"r2r-{i}" for i in range(40)] + [f"r2r-{i}" for i in range(10)]
    assert [r.traj_id for r in by_src["rxr"]][:12] == [f"rxr-{i}" for i in range(10)] + ["rxr-0", "rxr-1"]
    # exact content round trip
    orig = {r.traj_id: r for r in synth("gem", 30, seed=1)()}
    for r in by_src["gemini"]:
        o = orig[r.traj_id]
        assert r.instruction == o.instruction and r.scene_id == o.scene_id and r.start_yaw == o.start_yaw
        assert np.array_equal(r.tokens, o.tokens) and r.tokens.dtype == np.int32
        assert np.array_equal(r.path, o.path)
        assert (r.nodes is None) == (o.nodes is None)
    # random access matches streaming, including negative indices
    assert ds[37].traj_id == recs[37].traj_id and ds[-1].traj_id == recs[-1].traj_id
    with pytest.raises(IndexError):
        ds[100]
    # interleaved: every shard holds every source
    src = ds.source_ids()
    assert all(len(set(src[i : i + 32].tolist())) == 3 for i in range(0, 96, 32))
    # on-disk tokens are compact
    assert np.load(tmp_path / "set" / "shard_00000" / "tok.npy", mmap_mode="r").dtype == np.uint16


def test_batch_padding_and_truncation(tmp_path):
    build_pretrain_set([SourceSpec("a", 1, 1.0, synth("a", 20))], tmp_path / "s", total=20, shard_size=8)
    ds = PretrainSet(tmp_path / "s")
    b = ds.batch([0, 5, 19], max_len=6)
    assert b["input_ids"].shape[0] == 3 and b["input_ids"].shape[1] <= 6
    for row, i in zip(range(3), [0, 5, 19]):
        t = ds[i].tokens
        L = int(b["attention_mask"][row].sum())
        assert L == min(len(t), 6) and int(b["input_ids"][row, L - 1]) == 102  # [SEP] kept last
        assert (b["input_ids"][row, L:] == 0).all()
    assert b["task_id"].tolist() == [1, 1, 1]


def test_errors_are_clear(tmp_path):
    with pytest.raises(ValueError, match="yielded no records"):
        build_pretrain_set([SourceSpec("empty", 1, 1.0, lambda: iter(()))], tmp_path / "e", total=3)
    with pytest.raises(ValueError, match="unique"):
        build_pretrain_set([SourceSpec("a", 1, 1, synth("a", 3)), SourceSpec("a", 1, 1, synth("a", 3))],
                           tmp_path / "u", total=3)
    with pytest.raises(ValueError, match="max_cycles"):
        build_pretrain_set([SourceSpec("short", 1, 1.0, synth("s", 2), max_cycles=1)], tmp_path / "c", total=5)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    with pytest.raises(FileExistsError):
        build_pretrain_set([SourceSpec("a", 1, 1.0, synth("a", 3))], tmp_path / "full", total=3)
    with pytest.raises(FileNotFoundError, match="interrupted"):
        PretrainSet(tmp_path / "nothing")


def test_config_sources_from_episode_file(tmp_path):
    from etp_rl.data.vlnce_files import save_episodes

    eps = [VLNEpisode(episode_id=i, trajectory_id=i, scene_id="house_7", start_position=(0.0, 0.0, 0.0),
                      start_rotation=(0.0, float(np.sin(0.25)), 0.0, float(np.cos(0.25))),
                      instruction=Instruction(f"walk to the kitchen number {i}"),
                      goals=(Goal((1.0, 0.0, 1.0)),), reference_path=((0.0, 0.0, 0.0), (1.0, 0.0, 1.0)))
           for i in range(5)]
    f = save_episodes(tmp_path / "train.json.gz", eps)
    fake_tok = lambda texts: [(101, *[len(w) for w in t.split()], 102) for t in texts]  # noqa: E731
    recs = list(episode_records(eps, source="r2r", tokenize=fake_tok))
    assert recs[0].tokens.tolist() == [101, 4, 2, 3, 7, 6, 1, 102] and recs[0].start_yaw == pytest.approx(0.5)
    cfg = PretrainSetConfig.from_dict({"total": 12, "shard_size": 5, "sources": [
        {"name": "r2r", "path": str(f), "task_id": 1, "ratio": 2}, {"name": "aug", "path": str(f), "task_id": 3}]})
    build_pretrain_set(sources_from_config(cfg, tokenize=fake_tok), tmp_path / "mix", total=cfg.total,
                       shard_size=cfg.shard_size)
    ds = PretrainSet(tmp_path / "mix")
    assert np.bincount(ds.task_ids()).tolist() == [0, 8, 0, 4]
    assert ds[0].scene_id == "house_7" and ds[0].path.shape == (2, 3)
    assert json.loads((tmp_path / "mix" / "manifest.json").read_text())["scenes"] == ["house_7"]


if __name__ == "__main__":
    pytest.main([__file__])
