"""``logger=[...]``: each TorchRL tracker receives the same scalars as the canonical ``metrics.jsonl``."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from etp_rl.runtime import MetricsLogger, read_jsonl
from etp_rl.runtime.trackers import Trackers, close_all, open_trackers

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "stages"))

ROWS = [{"iteration": 0, "train/loss": 2.5, "train/acc": 0.25, "eval/success": None, "note": "x"},
        {"iteration": 1, "train/loss": 1.75, "train/acc": 0.5, "eval/success": 0.5, "flag": True},
        {"iteration": 2, "train/loss": 1.0, "train/acc": 0.75, "eval/nan": float("nan")}]


def _scalars(rows) -> dict[str, list[tuple[int, float]]]:
    """{tag: [(step, value)]} of the finite numbers in metrics rows (what every tracker must hold)."""
    out: dict[str, list[tuple[int, float]]] = {}
    for r in rows:
        for k, v in r.items():
            if k != "iteration" and isinstance(v, int | float) and not isinstance(v, bool) and v == v:
                out.setdefault(k, []).append((r["iteration"], float(v)))
    return out


def _log(tmp_path, names, **kw) -> tuple[Trackers, dict]:
    t = open_trackers(names, tmp_path, exp_name="test-run", settings=kw, config={"seed": 0, "model": {"h": 32}})
    m = MetricsLogger(tmp_path, sinks=t)
    for r in ROWS:
        m.log(r)
    want = _scalars(read_jsonl(tmp_path / "metrics.jsonl"))
    assert set(want) == {"train/loss", "train/acc", "eval/success"}
    return t, want


def _tb_scalars(folder: Path) -> dict[str, list[tuple[int, float]]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    ea = EventAccumulator(str(folder))
    ea.Reload()
    return {tag: [(e.step, e.value) for e in ea.Scalars(tag)] for tag in ea.Tags()["scalars"]}


def test_tensorboard_event_files_hold_the_jsonl_scalars(tmp_path):
    pytest.importorskip("tensorboard")
    t, want = _log(tmp_path, ["tensorboard"])
    close_all()
    got = _tb_scalars(tmp_path / "trackers" / "test-run")
    assert set(got) == set(want)
    for tag, pts in want.items():
        assert [s for s, _ in got[tag]] == [s for s, _ in pts]
        assert [v for _, v in got[tag]] == pytest.approx([v for _, v in pts], rel=1e-6)


def test_mlflow_local_file_store(tmp_path):
    mlflow = pytest.importorskip("mlflow")
    t, want = _log(tmp_path, ["mlflow"])
    run_id = mlflow.active_run().info.run_id
    close_all()
    client = mlflow.tracking.MlflowClient(tracking_uri=(tmp_path / "trackers" / "mlruns").as_uri())
    for tag, pts in want.items():
        hist = sorted((m.step, m.value) for m in client.get_metric_history(run_id, tag))
        assert [st for st, _ in hist] == [st for st, _ in pts], tag
        assert [v for _, v in hist] == pytest.approx([v for _, v in pts]), tag
    assert client.get_run(run_id).data.params["model.h"] == "32"


def test_wandb_offline(tmp_path, monkeypatch):
    pytest.importorskip("wandb")
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_SILENT", "true")
    t, want = _log(tmp_path, ["wandb"])
    run = t.loggers["wandb"].experiment
    assert run.offline
    summary = dict(run.summary)
    close_all()
    assert summary["train/loss"] == 1.0 and summary["train/acc"] == 0.75 and summary["eval/success"] == 0.5
    runs = list((tmp_path / "trackers" / "wandb").glob("offline-run-*"))
    assert len(runs) == 1 and list(runs[0].glob("*.wandb"))  # the offline run, ready for `wandb sync`


def test_torchrl_csv_logger(tmp_path):
    t, want = _log(tmp_path, ["csv"])
    close_all()
    f = tmp_path / "trackers" / "test-run" / "scalars" / "train" / "loss.csv"
    assert f.is_file()
    vals = [tuple(float(x) for x in ln.split(",")) for ln in f.read_text().splitlines() if ln.strip()]
    assert [x for v in vals for x in v] == pytest.approx([x for s, v in want["train/loss"] for x in (s, v)])


def test_unknown_tracker_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match=r"unknown tracker\(s\) \['neptune'\]; allowed: any subset of"):
        open_trackers(["tensorboard", "neptune"], tmp_path, exp_name="x")
    assert open_trackers([], tmp_path, exp_name="x") is None


def test_sft_stage_logs_to_tensorboard_what_metrics_jsonl_holds(tmp_path):
    pytest.importorskip("tensorboard")
    from _box_world import box_cfg

    from etp_rl.train import run_stage

    run_stage(box_cfg("sft", tmp_path, "logger=[tensorboard]", "sft.num_iters=2", "sft.num_envs=4",
                      "sft.eval_every=2", "sft.eval_episodes=2"))
    close_all()
    want = _scalars(read_jsonl(tmp_path / "metrics.jsonl"))
    got = _tb_scalars(next((tmp_path / "trackers").iterdir()))
    assert "train/loss_bc" in got and "eval/success" in got
    assert set(got) == set(want)
    for tag, pts in want.items():
        assert [v for _, v in got[tag]] == pytest.approx([v for _, v in pts], rel=1e-6, abs=1e-6), tag
