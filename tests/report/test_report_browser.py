"""report.html in headless Chromium: no console errors, the filters change the visible rows, the numbers
shown equal metrics.json, the episode view draws; a screenshot is written. Skips, with the reason, without
Chromium."""

from __future__ import annotations

import json
import time

import pytest
from _browser import chromium, console_errors, missing
from _page import page_data

from etp_rl.report import write_report
from etp_rl.runtime import read_jsonl

pytestmark = pytest.mark.skipif(missing() is not None, reason=str(missing()))


def _open(driver, page):
    driver.get(page.resolve().as_uri())
    for _ in range(50):  # the page renders synchronously on load; wait for the row counter
        if driver.execute_script("return document.getElementById('row-count').textContent"):
            return
        time.sleep(0.1)


def _visible_rows(driver, table="episodes") -> int:
    return driver.execute_script(f"return [...document.querySelectorAll('#{table} tbody tr')]"
                                 ".filter(r => !r.hidden && r.offsetParent !== null).length")


def _set(driver, element_id: str, value: str) -> None:
    driver.execute_script("const e = document.getElementById(arguments[0]); e.value = arguments[1];"
                          "e.dispatchEvent(new Event('input', {bubbles: true}));", element_id, value)


def test_report_in_chromium(eval_runs, tmp_path):
    run = eval_runs[0]
    page = run / "report.html"
    metrics = json.loads((run / "metrics.json").read_text())
    rows = read_jsonl(run / "episodes.jsonl")
    kinds = [e["runs"][0]["kind"] for e in page_data(page)["episodes"]]
    with chromium() as d:
        _open(d, page)
        assert console_errors(d) == []
        # the metrics table shows metrics.json: full value in data-value, 3 decimals in the text
        cells = d.execute_script("return [...document.querySelectorAll('#metrics-table td[data-metric]')]"
                                 ".map(td => [td.dataset.metric, td.dataset.value, td.textContent])")
        assert len(cells) == 9
        for key, value, text in cells:
            assert float(value) == metrics[key], key
            assert text == (str(int(metrics[key])) if key == "num_episodes" else f"{metrics[key]:.3f}"), key
        assert _visible_rows(d) == len(rows)
        # the failure-kind filter: as many rows as episodes of that kind
        kind = max(set(kinds), key=kinds.count)
        _set(d, "kind-filter", kind)
        assert _visible_rows(d) == kinds.count(kind) < len(rows)
        assert d.find_element("id", "row-count").text == f"{kinds.count(kind)} of {len(rows)} episodes"
        # the metric filter: PL >= its median
        _set(d, "kind-filter", "")
        thr = sorted(r["path_length"] for r in rows)[len(rows) // 2]
        _set(d, "metric-filter", "PL")
        _set(d, "metric-value", str(thr))
        assert _visible_rows(d) == sum(r["path_length"] >= thr - 1e-9 for r in rows)
        _set(d, "metric-value", "")
        # sorting by NE (descending on the first click)
        d.execute_script("document.querySelector('#episodes th[data-sort=NE]').click()")
        ne = d.execute_script("return [...document.querySelectorAll('#episodes tbody tr')]"
                              ".map(r => r.querySelector('td[data-m=NE]').textContent)")
        assert [float(x) for x in ne] == sorted((round(r["distance_to_goal"], 2) for r in rows), reverse=True)
        # the episode view: map with reference + trajectory, steps, probabilities of a chosen step
        d.execute_script("document.querySelector('#episodes tbody tr').click()")
        d.execute_script("document.querySelector('#steps-table tbody tr').click()")
        assert d.execute_script("return document.querySelectorAll('#map polyline').length") >= 2
        assert d.execute_script("return document.querySelectorAll('#prob-bars .row').length") >= 1
        assert console_errors(d) == []
        shot = tmp_path / "report.png"
        d.save_screenshot(str(shot))
        assert shot.stat().st_size > 20_000


def test_paired_view_in_chromium(eval_runs, tmp_path):
    plain, shuffled = eval_runs
    page = write_report([plain, shuffled], out=tmp_path / "compare.html")
    a = {r["episode_id"]: r["success"] for r in read_jsonl(plain / "episodes.jsonl")}
    b = {r["episode_id"]: r["success"] for r in read_jsonl(shuffled / "episodes.jsonl")}
    differ = sum(a[k] != b[k] for k in a)
    with chromium() as d:
        _open(d, page)
        assert console_errors(d) == []
        assert d.execute_script("return document.getElementById('paired').hidden") is False
        assert _visible_rows(d, "paired-table") == differ
        d.execute_script("document.getElementById('paired-differ').click()")
        assert _visible_rows(d, "paired-table") == len(a)
        d.execute_script("document.querySelector('#paired-table tbody tr').click()")
        assert d.execute_script("return document.querySelectorAll('.tabs button').length") == 2
        assert console_errors(d) == []
