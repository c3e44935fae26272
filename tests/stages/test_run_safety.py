"""Nothing wrong goes through silently: config errors before any work, one run per folder, unreadable
checkpoints named (and skipped on resume), checkpoint retention, resumable evaluation that is exactly one
evaluation. All on the tiny box world."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time

import pytest
import torch

from _box_world import box_cfg, interrupt_after, kill_eval_after
from etp_rl.runtime import load_checkpoint, read_jsonl, save_checkpoint
from etp_rl.train import run_stage

torch.set_num_threads(1)

PRETRAIN = ("pretrain.num_steps=6", "pretrain.val_every=2", "pretrain.num_collect_episodes=8", "pretrain.val_samples=4",
            "pretrain.batch_size=8", "pretrain.report_split=null", "pretrain.optim.warmup_steps=1")


@pytest.fixture(scope="module")
def pretrained(tmp_path_factory):
    """An uninterrupted 6-step pretraining, validated (and checkpointed) every 2 steps."""
    d = tmp_path_factory.mktemp("pretrain_full")
    run_stage(box_cfg("pretrain", d, *PRETRAIN))
    return d


# ------------------------------------------------------------------------------------------- config errors
@pytest.mark.parametrize("stage,override,message", [
    ("sft", "sft.num_iters=-1", r"sft\.num_iters=-1: must be an integer >= 1"),
    ("pretrain", "pretrain.num_steps=-1", r"pretrain\.num_steps=-1: must be an integer >= 1"),
    ("sft", "sft.num_envs=0", r"sft\.num_envs=0: must be an integer >= 1"),
    ("pretrain", "pretrain.batch_size=0", r"pretrain\.batch_size=0: must be an integer >= 1"),
    ("sft", "resume=maybe", r"resume='maybe': must be true or false"),
    ("eval", "seed=abc", r"seed='abc': must be an integer >= 0"),
    ("pretrain", "num_threads=0", r"num_threads=0: must be null or an integer >= 1"),
    ("rft", "rft.optim.lr=0", r"rft\.optim\.lr=0(\.0)?: must be a number in \(0"),
    ("pipeline", "rft.group_size=0", r"rft\.group_size=0: must be an integer >= 1"),
    ("pretrain", "keep_checkpoints=0", r"keep_checkpoints=0: must be an integer >= 1"),
    ("sft", "device=gpu", r"device='gpu': must be auto \| cpu \| cuda \| cuda:N"),
    ("sft", "logger=[tensorbord]", r"logger=\['tensorbord'\]: must be a list of any of csv \| tensorboard"),
    ("sft", "sft.collector=dask", r"sft\.collector='dask': must be one of local \| ray"),
    ("rft", "rft.joint_update=true", r"rft\.joint_update=true with rft\.loss\.aggregation='step_then_time'"),
])
def test_bad_config_fails_before_any_work_naming_the_key(tmp_path, stage, override, message):
    d = tmp_path / "run"
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=message):
        run_stage(box_cfg(stage, d, override, "eval.policy=expert"))
    assert time.perf_counter() - t0 < 5.0
    assert not (d / "config.yaml").exists()  # nothing was started


def test_cli_reports_a_bad_key_with_exit_code_2(tmp_path):
    res = subprocess.run([sys.executable, "-m", "etp_rl.train", "stage=sft", "sft.num_iters=-1",
                          f"hydra.run.dir={tmp_path}"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stderr[-2000:]
    assert "sft.num_iters=-1: must be an integer >= 1" in res.stderr


# ------------------------------------------------------------------------------------------- run folder lock
def test_second_run_in_a_folder_fails_naming_the_holder_and_a_stale_lock_does_not_block(tmp_path):
    d = tmp_path / "run"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from etp_rl.runtime import lock_run_folder; "
         "lock_run_folder(sys.argv[1]); print('locked', flush=True); time.sleep(300)", str(d)],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        eval_cfg = ("eval.policy=expert", "eval.num_envs=4", "eval.num_episodes=4")
        with pytest.raises(RuntimeError, match=rf"in use by pid {holder.pid} on host {re.escape(socket.gethostname())}"):
            run_stage(box_cfg("eval", d, *eval_cfg))
        assert not (d / "config.yaml").exists() and not (d / "episodes.jsonl").exists()
    finally:
        os.kill(holder.pid, signal.SIGKILL)  # the holder dies without releasing anything by hand
        holder.wait()
    assert str(holder.pid) in (d / ".run.lock").read_text()  # the stale lock file is still there
    summary = run_stage(box_cfg("eval", d, *eval_cfg, "resume=true"))
    assert summary["num_episodes"] == 4


# ------------------------------------------------------------------------------------------- checkpoints
def test_unreadable_checkpoint_is_named(tmp_path):
    good = save_checkpoint(tmp_path / "good.pt", {"model": {"w": torch.arange(1000.0)}, "iteration": 1})
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"this is not a checkpoint" * 10)
    for bad in (truncated, garbage):
        with pytest.raises(RuntimeError, match=re.escape(str(bad))):
            load_checkpoint(bad)
    assert torch.equal(load_checkpoint(good)["model"]["w"], torch.arange(1000.0))


def test_retention_keeps_best_and_the_last_k(pretrained):
    names = sorted(p.name for p in (pretrained / "checkpoints").iterdir())
    assert names == ["best.pt", "ckpt_4.pt", "ckpt_6.pt"]  # default keep_checkpoints=2; 2 was pruned
    ckpt = load_checkpoint(pretrained / "checkpoints" / "ckpt_6.pt")
    assert ckpt["stage"] == "pretrain" and ckpt["iteration"] == 6 and ckpt["model_cfg"]["hidden_size"] == 32


def _same_model(a, b) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_pretrain_killed_and_resumed_is_bit_identical(pretrained, tmp_path, monkeypatch):
    with monkeypatch.context() as m:
        interrupt_after(m, 3)  # killed after iteration 3: ckpt_2 is the latest
        with pytest.raises(KeyboardInterrupt):
            run_stage(box_cfg("pretrain", tmp_path, *PRETRAIN))
    run_stage(box_cfg("pretrain", tmp_path, *PRETRAIN, "resume=true"))
    full = load_checkpoint(pretrained / "checkpoints" / "ckpt_6.pt")
    resumed = load_checkpoint(tmp_path / "checkpoints" / "ckpt_6.pt")
    assert _same_model(full["model"], resumed["model"])
    keys = ("iteration", "train/loss", "train/sap_acc", "train/mlm_acc", "val/score")
    a = [[r.get(k) for k in keys] for r in read_jsonl(pretrained / "metrics.jsonl")]
    b = [[r.get(k) for k in keys] for r in read_jsonl(tmp_path / "metrics.jsonl")]
    assert a == b and len(a) == 6


def test_resume_falls_back_past_a_truncated_latest_checkpoint(pretrained, tmp_path, caplog):
    import shutil

    shutil.copytree(pretrained, tmp_path / "run")
    run = tmp_path / "run"
    latest = run / "checkpoints" / "ckpt_6.pt"
    original = load_checkpoint(latest)["model"]
    latest.write_bytes(latest.read_bytes()[:1000])  # a write cut short (full disk, copy interrupted)
    with caplog.at_level("WARNING"):
        run_stage(box_cfg("pretrain", run, *PRETRAIN, "resume=true"))
    assert any("ckpt_6.pt" in r.getMessage() and "falling back" in r.getMessage() for r in caplog.records)
    assert (run / "checkpoints" / "ckpt_6.pt.corrupt").is_file()
    redone = load_checkpoint(run / "checkpoints" / "ckpt_6.pt")  # steps 4 and 5 trained again from ckpt_4
    assert redone["iteration"] == 6 and _same_model(redone["model"], original)
    assert [r["iteration"] for r in read_jsonl(run / "metrics.jsonl")] == list(range(6))


# ------------------------------------------------------------------------------------------- resumable eval
EVAL = ("eval.num_envs=2", "eval.num_episodes=6", "eval.split=val_unseen")


def _killed_eval(monkeypatch, d, *overrides) -> None:
    with monkeypatch.context() as m:
        kill_eval_after(m, 3)
        with pytest.raises(KeyboardInterrupt):
            run_stage(box_cfg("eval", d, *EVAL, *overrides))
    assert len(read_jsonl(d / "episodes.jsonl")) == 3


def test_resumed_eval_is_the_same_evaluation(tmp_path, monkeypatch):
    """The cap counts the episodes done before the kill, and resumed rows keep their split's dataset_index."""
    full = run_stage(box_cfg("eval", tmp_path / "full", *EVAL, "eval.policy=random"))
    _killed_eval(monkeypatch, tmp_path / "cut", "eval.policy=random")
    resumed = run_stage(box_cfg("eval", tmp_path / "cut", *EVAL, "eval.policy=random", "resume=true"))
    key = lambda r: (r["dataset_index"], r["episode_id"])  # noqa: E731
    a = sorted(read_jsonl(tmp_path / "full" / "episodes.jsonl"), key=key)
    b = sorted(read_jsonl(tmp_path / "cut" / "episodes.jsonl"), key=key)
    assert [key(r) for r in a] == [key(r) for r in b] and len(b) == 6
    assert resumed["num_episodes"] == full["num_episodes"] == 6


def _planner_checkpoint(path, seed: int):
    from etp_rl.stages.common import build_env, build_planner

    cfg = box_cfg("eval", path.parent)
    torch.manual_seed(seed)
    planner = build_planner(cfg, build_env(cfg, split="val_unseen", num_envs=1, schedule="sequential"))
    return save_checkpoint(path, {"model": planner.state_dict(), "stage": "sft", "iteration": seed})


@pytest.mark.parametrize("change", ["policy", "split", "init_from"])
def test_resume_with_another_evaluation_is_refused(tmp_path, monkeypatch, change):
    a, b = _planner_checkpoint(tmp_path / "a.pt", 1), _planner_checkpoint(tmp_path / "b.pt", 2)
    first = {"policy": ("eval.policy=expert",), "split": ("eval.policy=expert",),
             "init_from": ("eval.policy=planner", f"init_from={a}")}[change]
    second = {"policy": ("eval.policy=stop",), "split": ("eval.policy=expert", "eval.split=val_seen"),
              "init_from": ("eval.policy=planner", f"init_from={b}")}[change]
    d = tmp_path / "run"
    _killed_eval(monkeypatch, d, *first)
    what = {"policy": "policy: 'expert' before, 'stop' now", "split": "split: 'val_unseen' before, 'val_seen' now",
            "init_from": "checkpoint: "}[change]
    with pytest.raises(ValueError, match=re.escape(what)):
        run_stage(box_cfg("eval", d, *EVAL, *second, "resume=true"))
    assert len(read_jsonl(d / "episodes.jsonl")) == 3  # nothing appended


def test_pipeline_resumes_a_killed_evaluation(tmp_path, monkeypatch):
    cfg = ("pipeline.stages=[pretrain]", "pipeline.eval_episodes=6", "eval.num_envs=2", *PRETRAIN[:-1],
           "pretrain.num_steps=2")
    with monkeypatch.context() as m:
        kill_eval_after(m, 3)
        with pytest.raises(KeyboardInterrupt):
            run_stage(box_cfg("pipeline", tmp_path, *cfg))
    table = run_stage(box_cfg("pipeline", tmp_path, *cfg, "resume=true"))
    import json

    info = json.loads((tmp_path / "eval_pretrain" / "info.json").read_text())
    assert info["resumed_from"] == 3 and table["pretrain"]["num_episodes"] == 6
    assert len(read_jsonl(tmp_path / "eval_pretrain" / "episodes.jsonl")) == 6


def test_rft_killed_and_resumed_equals_uninterrupted_run(tmp_path, monkeypatch):
    """The GRPO loss state (frozen reference included) is restored with the rest of the run."""
    rft = ("rft.num_iters=3", "rft.group_size=2", "rft.num_groups=2", "rft.eval_every=1", "rft.eval_episodes=2",
           "rft.optim.lr=1e-3")
    run_stage(box_cfg("rft", tmp_path / "full", *rft))
    with monkeypatch.context() as m:
        interrupt_after(m, 2)
        with pytest.raises(KeyboardInterrupt):
            run_stage(box_cfg("rft", tmp_path / "cut", *rft))
    run_stage(box_cfg("rft", tmp_path / "cut", *rft, "resume=true"))
    a = load_checkpoint(tmp_path / "full" / "checkpoints" / "ckpt_3.pt")
    b = load_checkpoint(tmp_path / "cut" / "checkpoints" / "ckpt_3.pt")
    assert _same_model(a["model"], b["model"]) and _same_model(a["loss"], b["loss"])
    assert sorted(a) == sorted(b) and {"model_cfg", "env_state", "optimizer", "loss"} <= set(a)


@pytest.mark.parametrize("overrides", [[], ["stage=pretrain"], ["stage=sft", "sft=improved"], ["stage=rft", "rft=improved"],
                                       ["stage=rft", "rft=reference"], ["stage=sft", "env=r2r_graph"],
                                       ["stage=eval", "init_from=runs/x"], ["model=paper"]])
def test_shipped_configs_pass_the_checks(overrides):
    from hydra import compose, initialize_config_module

    from etp_rl.config.validation import check_config

    with initialize_config_module(version_base=None, config_module="etp_rl.conf"):
        check_config(compose("config", overrides=overrides))


def test_config_check_knows_every_tracker():
    from etp_rl.config import validation
    from etp_rl.runtime import trackers

    assert validation.TRACKERS == trackers.TRACKERS
