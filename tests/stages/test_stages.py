"""The stages run end to end on a tiny world, learn, write what they promise, and resume exactly."""

from __future__ import annotations

import json

import pytest
import torch

from _box_world import box_cfg, interrupt_after, kill_eval_after
from etp_rl.runtime import load_checkpoint, read_jsonl
from etp_rl.stages.rft import temperature_at
from etp_rl.train import run_stage

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def pretrained(tmp_path_factory):
    d = tmp_path_factory.mktemp("pretrain")
    cfg = box_cfg("pretrain", d, "pretrain.num_steps=40", "pretrain.num_collect_episodes=40",
                  "pretrain.val_samples=8", "pretrain.val_every=20", "pretrain.batch_size=16",
                  "pretrain.optim.lr=1e-3", "pretrain.optim.warmup_steps=5")
    run_stage(cfg)
    return d


def test_pretrain_learns_sap_and_writes_run(pretrained):
    rows = read_jsonl(pretrained / "metrics.jsonl")
    val = [r for r in rows if "val/sap_acc" in r]
    assert len(val) == 2
    first_loss = sum(r["train/sap_loss"] for r in rows[:5]) / 5
    last_loss = sum(r["train/sap_loss"] for r in rows[-5:]) / 5
    assert last_loss < first_loss  # SAP is learned
    for f in ("config.yaml", "metrics.csv", "curves.png", "checkpoints/best.pt", "checkpoints/ckpt_40.pt"):
        assert (pretrained / f).is_file(), f
    assert all(0.0 <= r["val/sap_acc_shuffled_text"] <= 1.0 for r in val)
    summary = json.loads((pretrained / "pretrain_summary.json").read_text())
    for k in ("sap_acc", "mlm_acc", "sap_acc_shuffled_text"):  # the reported split, from best.pt
        assert 0.0 <= summary[f"val_unseen/{k}"] <= 1.0, k
    assert summary["val_unseen/num_trajectories"] > 1


SFT = ("sft.num_iters=4", "sft.num_envs=4", "sft.eval_every=2", "sft.eval_episodes=4", "sft.optim.lr=1e-3")


def test_sft_resume_equals_uninterrupted_run(pretrained, tmp_path, monkeypatch):
    init = f"init_from={pretrained}"
    run_stage(box_cfg("sft", tmp_path / "full", *SFT, init))
    full = load_checkpoint(tmp_path / "full" / "checkpoints" / "ckpt_4.pt")
    with monkeypatch.context() as m:
        interrupt_after(m, 2)  # killed right after iteration 2 (checkpoint ckpt_2 written)
        with pytest.raises(KeyboardInterrupt):
            run_stage(box_cfg("sft", tmp_path / "cut", *SFT, init))
    run_stage(box_cfg("sft", tmp_path / "cut", *SFT, init, "resume=true"))
    resumed = load_checkpoint(tmp_path / "cut" / "checkpoints" / "ckpt_4.pt")
    for k, v in full["model"].items():
        assert torch.equal(v, resumed["model"][k]), k
    a = read_jsonl(tmp_path / "full" / "metrics.jsonl")
    b = read_jsonl(tmp_path / "cut" / "metrics.jsonl")
    assert [r["iteration"] for r in b] == [0, 1, 2, 3]
    assert [r["train/loss_bc"] for r in a] == pytest.approx([r["train/loss_bc"] for r in b])
    # trainable parameters moved away from the pretrained ones
    pre = load_checkpoint(pretrained / "checkpoints" / "best.pt")["model"]
    assert any(not torch.equal(pre[k], full["model"][k]) for k in pre)


def test_rft_trains_only_the_trainable_parts(pretrained, tmp_path):
    cfg = box_cfg("rft", tmp_path, "rft.num_iters=2", "rft.group_size=4", "rft.num_groups=2", "rft.eval_every=1",
                  "rft.eval_episodes=4", "rft.update_epochs=2", "rft.temperature=2", "rft.temperature_end=1",
                  "rft.select_metric=last", f"init_from={pretrained}")
    run_stage(cfg)
    pre = load_checkpoint(pretrained / "checkpoints" / "best.pt")["model"]
    post = load_checkpoint(tmp_path / "checkpoints" / "ckpt_2.pt")["model"]
    changed = {k.split(".")[0] for k in pre if not torch.equal(pre[k], post[k])}
    assert changed and changed <= {"dpft", "refine", "sap_head"}, changed
    rows = read_jsonl(tmp_path / "metrics.jsonl")
    assert {"train/reward", "train/clip_fraction", "train/kl_to_ref", "eval/success", "eval/spl"} <= set(rows[-1])
    assert [r["train/temperature"] for r in rows] == [2.0, 1.0]  # the "+ Temperature Scaling" schedule, 2 -> 1
    best = load_checkpoint(tmp_path / "checkpoints" / "best.pt")
    assert best["iteration"] == 2  # select_metric=last: best.pt is the newest checkpoint, whatever it scored
    # ... and eval/score stays the default SR + SPL, the best score that of the newest checkpoint
    assert [r["eval/score"] for r in rows] == pytest.approx([r["eval/success"] + r["eval/spl"] for r in rows])
    assert best["best_score"] == pytest.approx(rows[-1]["eval/score"])


def test_rft_logs_the_feature_cache_hit_rates(pretrained, tmp_path):
    """With ``env.perception.feature_cache`` the stage logs how many panoramas were not encoded again: a group's
    members start at one pose, and the second selection evaluation replays the first one's starts."""
    run_stage(box_cfg("rft", tmp_path, "rft.num_iters=2", "rft.group_size=4", "rft.num_groups=2", "rft.eval_every=1",
                      "rft.eval_episodes=4", "env.perception.feature_cache=10000", f"init_from={pretrained}"))
    first, second = read_jsonl(tmp_path / "metrics.jsonl")
    assert first["env/feature_cache_hit_rate"] > 0
    assert second["env/feature_cache_panoramas"] > first["env/feature_cache_panoramas"]
    assert second["env/feature_cache_encoded"] == second["env/feature_cache_panoramas"]  # nothing evicted yet
    assert second["eval/feature_cache_hit_rate"] > first["eval/feature_cache_hit_rate"]


def test_temperature_schedule_is_linear_from_start_to_end():
    assert [temperature_at(i, 5, 2.0, 1.0) for i in range(5)] == [2.0, 1.75, 1.5, 1.25, 1.0]
    assert [temperature_at(i, 3, 0.5, None) for i in range(3)] == [0.5, 0.5, 0.5]
    assert temperature_at(0, 1, 2.0, 1.0) == 2.0


def test_rft_joint_update_gives_the_per_rollout_loss(pretrained, tmp_path):
    """``rft.joint_update``: one loss call over the whole batch, the same loss as the G per-rollout calls
    (trajectory_mean) on the same rollouts (dropout off: the trainable parts draw their own masks per call)."""
    rows = {}
    for joint in ("false", "true"):
        d = tmp_path / joint
        run_stage(box_cfg("rft", d, "rft=improved", "rft.num_iters=1", "rft.group_size=4", "rft.num_groups=2",
                          "rft.eval_every=1", "rft.eval_episodes=4", f"rft.joint_update={joint}",
                          "model.dropout=0", "model.attn_dropout=0", "model.task_drop_prob=0",
                          f"init_from={pretrained}"))
        rows[joint] = read_jsonl(d / "metrics.jsonl")[0]
    a, b = rows["false"], rows["true"]
    assert a["train/reward"] == b["train/reward"] and a["train/steps"] == b["train/steps"]  # same rollouts
    for k in ("train/loss_objective", "train/kl_to_ref", "train/loss_kl_to_ref"):
        assert b[k] == pytest.approx(a[k], rel=1e-4, abs=1e-7), k


def test_eval_resumes_without_redoing_episodes(tmp_path, monkeypatch):
    cfg = box_cfg("eval", tmp_path, "eval.policy=expert", "eval.num_envs=4", "eval.split=val_unseen")
    with monkeypatch.context() as m:
        kill_eval_after(m, 3)
        with pytest.raises(KeyboardInterrupt):
            run_stage(cfg)
    assert len(read_jsonl(tmp_path / "episodes.jsonl")) == 3
    summary = run_stage(box_cfg("eval", tmp_path, "eval.policy=expert", "eval.num_envs=4", "eval.split=val_unseen",
                                "resume=true"))
    rows = read_jsonl(tmp_path / "episodes.jsonl")
    assert sorted(r["episode_id"] for r in rows) == sorted(set(r["episode_id"] for r in rows))
    assert len(rows) == 8 and summary["num_episodes"] == 8
    assert summary["success"] == pytest.approx(1.0)
    info = json.loads((tmp_path / "info.json").read_text())
    assert info["split"] == "val_unseen" and info["resumed_from"] == 3


def test_pipeline_chains_the_stages_and_tabulates(tmp_path):
    cfg = box_cfg("pipeline", tmp_path, "pretrain.num_steps=4", "pretrain.num_collect_episodes=8",
                  "pretrain.val_samples=4", "pretrain.val_every=4", "sft.num_iters=2", "sft.num_envs=4",
                  "sft.eval_every=2", "sft.eval_episodes=4", "rft.num_iters=1", "rft.group_size=2",
                  "rft.num_groups=2", "rft.eval_episodes=4", "pipeline.eval_episodes=4")
    table = run_stage(cfg)
    assert set(table) == {"pretrain", "sft", "rft"} and all(t["num_episodes"] == 4 for t in table.values())
    assert load_checkpoint(tmp_path / "sft" / "checkpoints" / "best.pt")["stage"] == "sft"
    assert "rft (val_unseen)" in (tmp_path / "results.md").read_text()


def test_unbuilt_or_bad_stage_inputs_fail_clearly(tmp_path):
    with pytest.raises(ValueError, match="init_from"):
        run_stage(box_cfg("eval", tmp_path, "eval.policy=planner"))
    with pytest.raises(ValueError, match="student_action"):
        run_stage(box_cfg("sft", tmp_path, "sft.student_action=greedy"))


if __name__ == "__main__":
    pytest.main([__file__])


def test_bf16_weights_and_fused_adamw_run_every_stage(tmp_path):
    """``model.bf16_training`` / ``bf16_inference`` with fused AdamW through the whole pipeline: every stage
    runs and its updates reach the fp32 weights (a stale bf16 copy under the fused optimizer once froze them)."""
    flags = ("model.bf16_training=true", "model.bf16_inference=true", "pretrain.optim.fused=true",
             "sft.optim.fused=true", "rft.optim.fused=true")
    cfg = box_cfg("pipeline", tmp_path, "pretrain.num_steps=8", "pretrain.num_collect_episodes=8",
                  "pretrain.val_samples=4", "pretrain.val_every=4", "pretrain.optim.lr=1e-3", "sft.num_iters=2",
                  "sft.num_envs=4", "sft.eval_every=1", "sft.eval_episodes=4", "rft.num_iters=1", "rft.group_size=2",
                  "rft.num_groups=2", "rft.eval_episodes=4", "pipeline.eval_episodes=4", *flags)
    table = run_stage(cfg)
    assert set(table) == {"pretrain", "sft", "rft"}
    rows = read_jsonl(tmp_path / "pretrain" / "metrics.jsonl")
    assert rows[-1]["train/loss"] < rows[0]["train/loss"]  # pretraining learns on the bf16 copies
    ckpt = {s: load_checkpoint(tmp_path / s / "checkpoints" / n)["model"]
            for s, n in (("pretrain", "ckpt_8.pt"), ("sft", "best.pt"), ("rft", "ckpt_1.pt"))}  # rft starts at sft best
    assert any(not torch.equal(ckpt["pretrain"][k], ckpt["sft"][k]) for k in ckpt["sft"])
    changed = {k.split(".")[0] for k in ckpt["rft"] if not torch.equal(ckpt["sft"][k], ckpt["rft"][k])}
    assert changed and changed <= {"dpft", "refine", "sap_head"}, changed
