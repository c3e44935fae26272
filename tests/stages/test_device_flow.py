"""``device=cpu`` through the whole pipeline: every call that moves data between the env's device and the
policy's is made (on the CPU both are the same device, so the calls are checked, not a speed-up)."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import EnvBase

from _box_world import box_cfg
from etp_rl.collectors import dagger
from etp_rl.stages import rft
from etp_rl.train import run_stage

torch.set_num_threads(1)
CPU = torch.device("cpu")


def test_pipeline_on_explicit_cpu_makes_every_device_crossing(tmp_path, monkeypatch):
    collectors, rollouts, moves = [], [], []
    orig_collector, orig_rollout, orig_to = dagger.Collector, EnvBase.rollout, TensorDict.to

    def collector(*a, **kw):
        collectors.append({k: kw.get(k) for k in ("policy_device", "env_device", "storing_device")})
        return orig_collector(*a, **kw)

    def rollout(self, *a, **kw):
        policy = a[1] if len(a) > 1 else kw.get("policy")
        params = list(policy.parameters()) if hasattr(policy, "parameters") else []
        rollouts.append({"auto_cast": kw.get("auto_cast_to_device"), "storing": kw.get("storing_device"),
                         "policy_device": params[0].device if params else None})
        return orig_rollout(self, *a, **kw)

    def to(self, *a, **kw):
        if a and isinstance(a[0], torch.device | str) and torch.device(a[0]) == CPU:
            moves.append(bool(kw.get("non_blocking")))
        return orig_to(self, *a, **kw)

    groups = []
    orig_group = rft.group_rollout

    def group_rollout(*a, **kw):
        groups.append(kw.get("storing_device"))
        return orig_group(*a, **kw)

    monkeypatch.setattr(rft, "group_rollout", group_rollout)
    monkeypatch.setattr(dagger, "Collector", collector)
    monkeypatch.setattr(EnvBase, "rollout", rollout)
    monkeypatch.setattr(TensorDict, "to", to)
    cfg = box_cfg("pipeline", tmp_path, "device=cpu", "pretrain.num_steps=4", "pretrain.num_collect_episodes=8",
                  "pretrain.val_samples=4", "pretrain.val_every=4", "sft.num_iters=2", "sft.num_envs=4",
                  "sft.eval_every=2", "sft.eval_episodes=4", "rft.num_iters=1", "rft.group_size=2",
                  "rft.num_groups=2", "rft.eval_episodes=4", "pipeline.eval_episodes=4")
    assert cfg.device == "cpu"
    table = run_stage(cfg)
    assert set(table) == {"pretrain", "sft", "rft"}
    # the DAgger collector got TorchRL's three device arguments
    assert collectors == [{"policy_device": CPU, "env_device": CPU, "storing_device": CPU}]
    planner_rollouts = [r for r in rollouts if r["policy_device"] is not None]
    assert planner_rollouts and all(r["policy_device"] == CPU for r in planner_rollouts)
    # every planner rollout (evaluation of each stage, RFT's group rollouts) casts to the policy's device per
    # step; the expert's pretraining rollouts stay on the env's device (the expert lives there)
    assert len(planner_rollouts) >= 5 and all(r["auto_cast"] for r in planner_rollouts), planner_rollouts
    assert groups == [CPU]  # the group rollouts' batch is returned on the learner's device
    assert moves.count(True) >= 10  # TorchRL's per-step moves (policy device, then env device) ran


def test_bad_device_value_fails_before_any_work(tmp_path):
    with pytest.raises(ValueError, match=r"device='gpu': must be auto \| cpu \| cuda \| cuda:N"):
        run_stage(box_cfg("eval", tmp_path, "device=gpu", "eval.policy=expert"))
    assert not (tmp_path / "config.yaml").exists()
