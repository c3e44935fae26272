"""``sft.collector=ray``: TorchRL's RayCollector on a local Ray cluster (``ray.init(num_cpus=2)``) gives the
same DAgger losses as the multiprocess ``Collector`` on a fixed seed."""

from __future__ import annotations

import os
from datetime import timedelta
from pathlib import Path

import pytest
import torch

import _box_world
from _box_world import box_cfg
from etp_rl.runtime import read_jsonl
from etp_rl.stages import sft
from etp_rl.train import run_stage

ray = pytest.importorskip("ray")
torchrl_ray = pytest.importorskip("torchrl.weight_update._ray")
torch.set_num_threads(1)
HERE = Path(__file__).resolve().parent

# teacher ratio 0, argmax students and no dropout / task drop: every executed action is the planner's greedy one,
# so a batch depends only on the env streams (seed, worker id) and the weights, which both collectors share.
# With dropout on, each worker draws its masks from its own process's RNG stream, which differs between a
# collector worker process and a Ray actor, and so do the batches.
SFT = ("sft.num_iters=3", "sft.num_envs=4", "sft.num_collectors=2", "sft.eval_every=3", "sft.eval_episodes=2",
       "sft.optim.lr=1e-2", "sft.student_action=argmax", "sft.teacher_initial=0.0", "model.dropout=0.0",
       "model.attn_dropout=0.0", "model.task_drop_prob=0.0", "device=cpu", "ray.num_cpus=2")


def _losses(tmp_path, name, *extra):
    run_stage(box_cfg("sft", tmp_path / name, *SFT, *extra))
    rows = read_jsonl(tmp_path / name / "metrics.jsonl")
    return [(r["train/loss_bc"], r["train/expert_agreement"], r["train/episodes"]) for r in rows]


def test_ray_collector_gives_the_multiprocess_losses(tmp_path, monkeypatch):
    # worker processes and Ray actors import the box world through this importable env factory
    monkeypatch.setattr(sft, "build_env", _box_world.build_env)
    # the weight-sync rendezvous waits for the Ray actors to start: 60 s by default, which a loaded CI box can miss
    monkeypatch.setattr(torchrl_ray, "_DIST_TIMEOUT", timedelta(seconds=300))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(HERE), str(HERE.parent / "envs"),
                                                      os.environ.get("PYTHONPATH", "")]))
    mp = _losses(tmp_path, "mp")
    try:
        on_ray = _losses(tmp_path, "ray", "sft.collector=ray")
    finally:
        ray.shutdown()
    assert len(mp) == len(on_ray) == 3
    for a, b in zip(mp, on_ray):
        assert a[0] == pytest.approx(b[0], rel=1e-5) and a[1:] == b[1:], (mp, on_ray)
    assert mp[0][0] != pytest.approx(mp[-1][0])  # the weights moved, and the Ray workers followed them


def test_bad_collector_value(tmp_path):
    with pytest.raises(ValueError, match=r"sft\.collector='spark': must be one of local \| ray"):
        run_stage(box_cfg("sft", tmp_path, "sft.collector=spark", "sft.num_iters=1", "sft.num_envs=2"))
