"""report.html without a browser: the inlined data equals the eval folder's files; it is offline and light."""

from __future__ import annotations

import json
import re
import shutil

import pytest
from _page import page_data

from etp_rl.report import FAILURE_KINDS, failure_kind, write_report
from etp_rl.report.__main__ import main
from etp_rl.runtime import read_jsonl


def test_stage_eval_writes_the_report_with_the_metrics(eval_runs):
    run = eval_runs[0]
    page = run / "report.html"
    assert page.is_file()  # eval.report defaults to true
    data = page_data(page)
    metrics = json.loads((run / "metrics.json").read_text())
    assert data["runs"][0]["metrics"] == metrics
    rows = read_jsonl(run / "episodes.jsonl")
    traces = {t["episode_id"]: t for t in read_jsonl(run / "trace.jsonl")}
    assert [e["id"] for e in data["episodes"]] == [str(r["episode_id"]) for r in rows]
    keys = data["metric_keys"]
    for e, r in zip(data["episodes"], rows):
        assert e["runs"][0]["m"] == [r[k] for k in keys]
        assert e["runs"][0]["kind"] == failure_kind(r, traces[r["episode_id"]]["start_distance"])
        assert e["instr"] == traces[r["episode_id"]]["instruction"]
    assert set(data["kinds"]) == set(FAILURE_KINDS)
    assert data["runs"][0]["info"]["split"] == "val_unseen"
    assert "init_from" in data["runs"][0]["config"]


def test_page_is_offline(eval_runs):
    html = (eval_runs[0] / "report.html").read_text()
    assert not re.search(r'<(script|link|img)[^>]+(src|href)="(https?:)?//', html)
    assert "fetch(" not in html and "XMLHttpRequest" not in html


def test_report_switch_off(tmp_path):
    from _box_world import box_cfg

    from etp_rl.train import run_stage

    run_stage(box_cfg("eval", tmp_path, "eval.policy=forward", "eval.num_envs=4", "eval.num_episodes=4",
                      "eval.report=false", "eval.trace=false"))
    assert (tmp_path / "episodes.jsonl").is_file()
    assert not (tmp_path / "report.html").exists() and not (tmp_path / "trace.jsonl").exists()
    page = write_report([tmp_path])  # still works without a trace: rows, metrics, no paths
    data = page_data(page)
    assert len(data["episodes"]) == 4 and "path" not in data["episodes"][0]["runs"][0]
    assert data["runs"][0]["traced"] is False


def test_paired_page_and_cli(eval_runs, tmp_path, capsys):
    plain, shuffled = eval_runs
    out = tmp_path / "cmp.html"
    assert main([f"plain={plain}", f"shuf={shuffled}", "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    data = page_data(out)
    assert [r["name"] for r in data["runs"]] == ["plain", "shuf"]
    assert all(len(e["runs"]) == 2 and all(e["runs"]) for e in data["episodes"])
    assert data["runs"][1]["info"]["shuffle_instructions"] is True


def test_a_1839_episode_page_stays_light(eval_runs, tmp_path):
    """R2R-CE val_unseen size: every episode's trace inlined, pictures capped; under 20 MB."""
    src = eval_runs[0]
    rows, traces = read_jsonl(src / "episodes.jsonl"), read_jsonl(src / "trace.jsonl")
    big = tmp_path / "big"
    big.mkdir()
    for f in ("metrics.json", "info.json", "config.yaml"):
        shutil.copy(src / f, big / f)
    with open(big / "episodes.jsonl", "w") as fe, open(big / "trace.jsonl", "w") as ft:
        for k in range(1839):
            r, t = dict(rows[k % len(rows)]), dict(traces[k % len(traces)])
            r["episode_id"] = t["episode_id"] = 10_000 + k
            fe.write(json.dumps(r) + "\n")
            ft.write(json.dumps(t) + "\n")
    page = write_report([big])
    size = page.stat().st_size + sum(f.stat().st_size for f in (big / "report_files").iterdir())
    assert len(page_data(page)["episodes"]) == 1839
    assert size < 20e6


def test_not_an_eval_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="episodes.jsonl"):
        write_report([tmp_path])


def test_pipeline_eval_folder_takes_the_parent_config(eval_runs, tmp_path):
    """stage=pipeline evaluates into <run>/eval_<stage>/ with the config one level up."""
    from etp_rl.report.load import load_run

    sub = tmp_path / "eval_sft"
    sub.mkdir()
    for f in ("episodes.jsonl", "metrics.json", "info.json"):
        shutil.copy(eval_runs[0] / f, sub / f)
    (tmp_path / "config.yaml").write_text("env:\n  name: box\n")
    assert load_run(sub).config == "env:\n  name: box\n"


def test_non_finite_numbers_become_null(eval_runs, tmp_path):
    """An unreachable goal's distance is infinite in trace.jsonl; the page's JSON has null there."""
    run = tmp_path / "inf"
    shutil.copytree(eval_runs[0], run)
    traces = read_jsonl(run / "trace.jsonl")
    traces[0]["path"][-1][3] = float("inf")
    (run / "trace.jsonl").write_text("".join(json.dumps(t) + "\n" for t in traces))
    data = page_data(write_report([run]))
    assert data["episodes"][0]["runs"][0]["path"][-1][2] is None
