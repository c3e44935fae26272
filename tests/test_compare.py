"""The paired comparison of evaluation folders: known means, differences and standard errors; bad input fails."""

from __future__ import annotations

import json

import numpy as np
import pytest

from etp_rl.compare import main, paired_differences, paired_table, parse_runs


def _eval(d, success):
    d.mkdir(parents=True)
    (d / "episodes.jsonl").write_text("".join(json.dumps({"episode_id": i, "success": s}) + "\n"
                                              for i, s in enumerate(success)))
    return d


def test_paired_differences_known_answer(tmp_path):
    a = [_eval(tmp_path / f"a{s}", x) for s, x in enumerate(([0, 1, 0, 1], [1, 1, 0, 0]))]
    b = [_eval(tmp_path / f"b{s}", x) for s, x in enumerate(([1, 1, 1, 1], [1, 1, 0, 1]))]
    runs = parse_runs([f"base={a[0]}", str(a[1]), f"new={b[0]}", str(b[1])])
    assert list(runs) == ["base", "new"] and runs["new"] == b
    assert parse_runs([f"base={a[0]}", f"base={a[1]}", f"new={b[0]}", f"new={b[1]}"]) == runs  # brace expansion
    table = paired_table(runs, ["success"]).splitlines()
    assert table[2].startswith("| base | 0.500 ± 0.000 |")
    d = np.array([1, 0, 1, 0, 0, 0, 0, 1])  # per-episode b - a, seed 0 then seed 1
    se = d.std(ddof=1) / np.sqrt(len(d))
    assert table[3] == f"| new | 0.875 ± 0.177 | +0.375 ± {se:.3f}; +0.500 / +0.250 |"


def test_mismatched_episodes_are_refused(tmp_path, capsys):
    a = _eval(tmp_path / "a", [0, 1, 0])
    b = _eval(tmp_path / "b", [0, 1])
    with pytest.raises(ValueError, match="not the same episodes"):
        paired_table(parse_runs([f"a={a}", f"b={b}"]), ["success"])
    with pytest.raises(ValueError, match=r"no metric \['spl'\]; the episodes have \['success'\]"):
        paired_table(parse_runs([f"a={a}"]), ["success", "spl"])
    assert main(["--runs", f"a={a}", f"b={tmp_path / 'missing'}", "--metrics", "success"]) == 1
    assert "episodes.jsonl" in capsys.readouterr().err


def test_plot_draws_the_paired_differences(tmp_path, capsys):
    a = [_eval(tmp_path / f"a{s}", x) for s, x in enumerate(([0, 1, 0, 1], [1, 1, 0, 0]))]
    b = [_eval(tmp_path / f"b{s}", x) for s, x in enumerate(([1, 1, 1, 1], [1, 1, 0, 1]))]
    tokens = [f"base={a[0]}", str(a[1]), f"new={b[0]}", str(b[1])]
    d = paired_differences(parse_runs(tokens), ["success"])["new"]["success"]
    assert d["mean"] == pytest.approx(0.375) and d["per_seed"] == pytest.approx([0.5, 0.25])
    out = tmp_path / "fig" / "delta.png"
    assert main(["--runs", *tokens, "--metrics", "success", "--plot", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"figure: {out}" in capsys.readouterr().out
    assert main(["--runs", f"base={a[0]}", "--metrics", "success", "--plot", str(tmp_path / "x.png")]) == 1
    assert "--plot needs a run beside the baseline" in capsys.readouterr().err
