"""Checkpoints are atomic and restore RNG state; the metrics log resumes without duplicate rows."""

from __future__ import annotations

import random

import pytest
import torch

from etp_rl.runtime import (
    MetricsLogger, latest_checkpoint, load_checkpoint, plot_curves, read_jsonl, rng_state, save_checkpoint,
    set_rng_state,
)


def test_checkpoint_round_trip_restores_rng(tmp_path):
    model = torch.nn.Linear(3, 2)
    torch.manual_seed(1)
    random.seed(1)
    save_checkpoint(tmp_path / "checkpoints" / "ckpt_5.pt", {"model": model.state_dict(), "iteration": 5,
                                                             "rng": rng_state()})
    a = (torch.rand(3), random.random())
    save_checkpoint(tmp_path / "checkpoints" / "ckpt_12.pt", {"iteration": 12, "rng": rng_state()})
    assert latest_checkpoint(tmp_path).name == "ckpt_12.pt"  # numeric, not lexicographic, order
    ck = load_checkpoint(tmp_path / "checkpoints" / "ckpt_5.pt")
    set_rng_state(ck["rng"])
    b = (torch.rand(3), random.random())
    assert torch.equal(a[0], b[0]) and a[1] == b[1]
    assert not list((tmp_path / "checkpoints").glob("*.tmp"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        load_checkpoint(tmp_path / "empty")


def test_metrics_logger_resume_drops_later_rows(tmp_path):
    log = MetricsLogger(tmp_path)
    for i in range(6):
        log.log({"iteration": i, "train/loss": torch.tensor(1.0 / (i + 1)), "inf": float("inf")})
    log2 = MetricsLogger(tmp_path, resume_from=3)
    log2.log({"iteration": 4, "train/loss": 0.5, "inf": 1.0})
    rows = read_jsonl(tmp_path / "metrics.jsonl")
    assert [r["iteration"] for r in rows] == [0, 1, 2, 3, 4]
    assert rows[0]["inf"] is None  # non-finite values are written as null, not invalid JSON
    assert (tmp_path / "metrics.csv").read_text().count("\n") == 6  # header + 5 rows
    png = plot_curves(rows, ["train/loss"], tmp_path / "curve.png")
    assert png.stat().st_size > 1000
    # a tuple shares one panel; keys no row has are dropped, and a panel left empty is not drawn (400 px a panel)
    from PIL import Image

    png = plot_curves(rows, [("train/loss", "inf", "absent"), ("absent",), "train/loss"], tmp_path / "grouped.png")
    assert Image.open(png).size[0] == 2 * 400


if __name__ == "__main__":
    pytest.main([__file__])
