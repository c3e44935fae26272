"""The stages on a GPU (``device=cuda``). Marked ``cuda``; they skip with the reason where there is no GPU.

Run them alone with ``pytest -m cuda`` (benchmarks/gpu_check.sh runs the whole suite, these included).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from _box_world import box_cfg, interrupt_after
from etp_rl.runtime import load_checkpoint, read_jsonl
from etp_rl.stages import common
from etp_rl.train import run_stage

pytestmark = [pytest.mark.cuda,
              pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU (torch.cuda.is_available() "
                                 "is False on this machine)")]

SMALL = ("pretrain.num_steps=8", "pretrain.num_collect_episodes=8", "pretrain.val_samples=4", "pretrain.val_every=4",
         "pretrain.optim.lr=1e-3", "sft.num_iters=2", "sft.num_envs=4", "sft.eval_every=2", "sft.eval_episodes=4",
         "rft.num_iters=1", "rft.group_size=2", "rft.num_groups=2", "rft.eval_episodes=4", "pipeline.eval_episodes=4")
SFT = ("sft.num_iters=4", "sft.num_envs=4", "sft.eval_every=2", "sft.eval_episodes=4", "sft.optim.lr=1e-3")


def _planners(monkeypatch) -> list:
    built = []
    orig = common.build_planner

    def spy(cfg, env):
        p = orig(cfg, env)
        built.append(p)
        return p

    for mod in ("pretrain", "sft", "rft", "evaluate"):
        monkeypatch.setattr(f"etp_rl.stages.{mod}.build_planner", spy)
    return built


def _all_cpu(obj) -> bool:
    if isinstance(obj, torch.Tensor):
        return obj.device.type == "cpu"
    if isinstance(obj, dict):
        return all(_all_cpu(v) for v in obj.values())
    if isinstance(obj, list | tuple):
        return all(_all_cpu(v) for v in obj)
    return True


def test_pipeline_runs_on_the_gpu_and_saves_cpu_checkpoints(tmp_path, monkeypatch):
    built = _planners(monkeypatch)
    table = run_stage(box_cfg("pipeline", tmp_path, "device=cuda", *SMALL))
    assert set(table) == {"pretrain", "sft", "rft"}
    assert built and all(next(p.parameters()).device.type == "cuda" for p in built)
    for stage in ("pretrain", "sft", "rft"):
        ckpt = load_checkpoint(tmp_path / stage / "checkpoints" / "best.pt")
        assert _all_cpu(ckpt), stage
    rows = read_jsonl(tmp_path / "pretrain" / "metrics.jsonl")
    assert rows[-1]["train/loss"] < rows[0]["train/loss"]


def test_cpu_bf16_paths_turn_into_autocast_on_the_gpu(tmp_path, monkeypatch):
    built = _planners(monkeypatch)
    flags = ("model.bf16_training=true", "model.bf16_inference=true", "pretrain.optim.fused=true",
             "sft.optim.fused=true", "rft.optim.fused=true")
    table = run_stage(box_cfg("pipeline", tmp_path, "device=cuda", *SMALL, *flags))
    assert set(table) == {"pretrain", "sft", "rft"}
    assert all(p.cfg.autocast_bf16 and not p.cfg.bf16_training and not p.cfg.bf16_inference for p in built)
    rows = read_jsonl(tmp_path / "pretrain" / "metrics.jsonl")
    assert rows[-1]["train/loss"] < rows[0]["train/loss"]  # fused CUDA AdamW steps reach the weights


@pytest.fixture(scope="module")
def pretrained(tmp_path_factory):
    d = tmp_path_factory.mktemp("pretrain_gpu")
    run_stage(box_cfg("pretrain", d, "device=cuda", "pretrain.num_steps=20", "pretrain.num_collect_episodes=20",
                      "pretrain.val_samples=8", "pretrain.val_every=10", "pretrain.batch_size=16",
                      "pretrain.optim.lr=1e-3"))
    return d


@pytest.mark.parametrize(("first", "then"), [("cuda", "cpu"), ("cpu", "cuda")])
def test_sft_started_on_one_device_resumes_on_the_other(pretrained, tmp_path, monkeypatch, first, then):
    init = f"init_from={pretrained}"
    with monkeypatch.context() as m:
        interrupt_after(m, 2)
        with pytest.raises(KeyboardInterrupt):
            run_stage(box_cfg("sft", tmp_path, *SFT, init, f"device={first}"))
    run_stage(box_cfg("sft", tmp_path, *SFT, init, f"device={then}", "resume=true"))
    rows = read_jsonl(tmp_path / "metrics.jsonl")
    assert [r["iteration"] for r in rows] == [0, 1, 2, 3]
    assert _all_cpu(load_checkpoint(tmp_path / "checkpoints" / "ckpt_4.pt"))


def test_rft_resumes_across_devices(pretrained, tmp_path, monkeypatch):
    args = ("rft.num_iters=4", "rft.group_size=2", "rft.num_groups=2", "rft.eval_every=2", "rft.eval_episodes=4",
            f"init_from={pretrained}")
    with monkeypatch.context() as m:
        interrupt_after(m, 2)
        with pytest.raises(KeyboardInterrupt):
            run_stage(box_cfg("rft", tmp_path, *args, "device=cuda"))
    run_stage(box_cfg("rft", tmp_path, *args, "device=cpu", "resume=true"))
    assert [r["iteration"] for r in read_jsonl(tmp_path / "metrics.jsonl")] == [0, 1, 2, 3]


def test_autocast_bf16_logits_match_fp32_on_the_gpu(tmp_path):
    cfg = box_cfg("eval", tmp_path, "device=cuda")
    env = common.build_env(cfg, split="val_unseen", num_envs=4, schedule="sequential")
    planner = common.build_planner(cfg, env).eval()
    obs = env.reset().to("cuda")
    with torch.no_grad():
        ref = planner(obs.clone())
        planner.cfg.autocast_bf16 = True
        planner.clear_text_cache()
        low = planner(obs.clone())
    legal = torch.isfinite(ref)
    assert torch.equal(legal, torch.isfinite(low))
    assert (ref[legal] - low[legal].float()).abs().max() < 0.1


@pytest.mark.skipif(torch.cuda.device_count() < 2, reason="DDP over NCCL needs 2 GPUs")
def test_torchrun_two_gpus_nccl(tmp_path):
    worker = Path(__file__).with_name("_ddp_worker.py")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2", "--master_port=29527", str(worker),
           str(tmp_path), "device=cuda"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=400)
    assert res.returncode == 0, res.stderr[-3000:]
    r0, r1 = (json.loads((tmp_path / f"rank{i}.json").read_text()) for i in (0, 1))
    assert r0["backend"] == r1["backend"] == "nccl" and {r0["device"], r1["device"]} == {"cuda:0", "cuda:1"}
    assert r0["sum"] == pytest.approx(r1["sum"], rel=1e-6)
