"""The sweep tabulator reads Hydra job folders and shows the overrides that vary with the last metrics."""

from __future__ import annotations

import json

import pytest

from etp_rl.tabulate import collect, main


def _job(d, overrides, rows):
    (d / ".hydra").mkdir(parents=True)
    (d / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in overrides))
    (d / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))


def test_tabulate_sweep(tmp_path, capsys):
    _job(tmp_path / "0", ["stage=rft", "rft.update_epochs=1"],
         [{"iteration": 0, "train/reward": 1.0}, {"iteration": 1, "eval/success": 0.5, "eval/score": 0.9}])
    _job(tmp_path / "1", ["stage=rft", "rft.update_epochs=2"],
         [{"iteration": 0, "train/reward": 2.0, "eval/success": 0.7, "eval/score": 1.2},
          {"iteration": 1, "eval/score": 1.0}])
    (tmp_path / "multirun.yaml").write_text("x")  # non-job files are ignored
    rows = collect(tmp_path)
    assert [r["rft.update_epochs"] for r in rows] == ["1", "2"]
    assert rows[1]["best/eval/score"] == 1.2 and rows[1]["eval/score"] == 1.0 and rows[0]["train/reward"] == 1.0
    assert main([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "rft.update_epochs" in out and "stage" not in out.splitlines()[0]  # constant overrides are hidden
    assert main([str(tmp_path / "missing")]) == 2


if __name__ == "__main__":
    pytest.main([__file__])
