"""Tabulate a Hydra multirun sweep: ``python -m etp_rl.tabulate runs/multirun/rft/<date> [--metric eval/success]``.

One row per job folder: the overrides that differ across jobs (from Hydra's ``.hydra/overrides.yaml``), then the
last logged value of each metric and the best validation score. Markdown to stdout; ``--csv FILE`` too.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path
from typing import Any

import yaml

from etp_rl.runtime import read_jsonl

__all__ = ["collect", "main"]

DEFAULT_METRICS = ("train/reward", "eval/success", "eval/spl", "eval/ndtw", "train/clip_fraction",
                   "train/kl_to_ref", "eval/score")


def _overrides(job: Path) -> dict[str, str]:
    f = job / ".hydra" / "overrides.yaml"
    if not f.is_file():
        return {}
    items = yaml.safe_load(f.read_text()) or []
    return dict(item.split("=", 1) for item in items if "=" in item)


def collect(sweep_dir: str | Path, metrics: tuple[str, ...] = DEFAULT_METRICS) -> list[dict[str, Any]]:
    """Rows ``{override: value, ..., metric: last value, "best/eval/score": max}`` for each job in the sweep."""
    rows = []
    for job in sorted((p for p in Path(sweep_dir).iterdir() if p.is_dir()), key=lambda p: (len(p.name), p.name)):
        log = read_jsonl(job / "metrics.jsonl")
        if not log:
            continue
        row: dict[str, Any] = {"job": job.name, **_overrides(job)}
        for m in metrics:
            vals = [r[m] for r in log if r.get(m) is not None]
            row[m] = vals[-1] if vals else None
        scores = [r["eval/score"] for r in log if r.get("eval/score") is not None]
        row["best/eval/score"] = max(scores) if scores else None
        row["iterations"] = max(r.get("iteration", -1) for r in log) + 1
        rows.append(row)
    return rows


def _fmt(v: Any) -> str:
    return f"{v:.4f}" if isinstance(v, float) else ("" if v is None else str(v))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep_dir")
    ap.add_argument("--metric", action="append", help="metric key (repeatable); default: reward, SR, SPL, ...")
    ap.add_argument("--csv", help="also write the table as CSV")
    a = ap.parse_args(argv)
    if not Path(a.sweep_dir).is_dir():
        print(f"error: {a.sweep_dir} is not a folder (expected a Hydra multirun sweep dir)", file=sys.stderr)
        return 2
    rows = collect(a.sweep_dir, tuple(a.metric) if a.metric else DEFAULT_METRICS)
    if not rows:
        print(f"error: no job folder with metrics.jsonl under {a.sweep_dir}", file=sys.stderr)
        return 2
    keys = list(dict.fromkeys(k for r in rows for k in r))
    varying = [k for k in keys if k in ("job",) or len({str(r.get(k)) for r in rows}) > 1 or "/" in k or k == "iterations"]
    print("| " + " | ".join(varying) + " |")
    print("|" + "---|" * len(varying))
    for r in rows:
        print("| " + " | ".join(_fmt(r.get(k)) for k in varying) + " |")
    if a.csv:
        with open(a.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
