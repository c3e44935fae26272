"""Append-only JSONL + CSV metrics log (one row per logging event), safe to resume."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

__all__ = ["MetricsLogger", "read_jsonl"]


def _scalar(v: Any) -> Any:
    if hasattr(v, "item"):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


class MetricsLogger:
    """Writes ``metrics.jsonl`` (every key) and ``metrics.csv`` (columns fixed by the first row) in ``run_dir``.

    On resume, rows with ``iteration > resume_from`` are dropped so the log equals an uninterrupted run's.
    ``sinks`` (e.g. ``runtime.trackers.Trackers``) get each row after it is written here (``sink.log(row)``).
    """

    def __init__(self, run_dir: str | Path, resume_from: int | None = None, sinks=None) -> None:
        self.sinks = [s for s in (sinks if isinstance(sinks, list | tuple) else [sinks]) if s is not None]
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.jsonl = self.run_dir / "metrics.jsonl"
        self.csv = self.run_dir / "metrics.csv"
        rows = read_jsonl(self.jsonl) if (resume_from is not None and self.jsonl.exists()) else []
        rows = [r for r in rows if r.get("iteration", -1) <= (resume_from if resume_from is not None else -1)]
        self._columns: list[str] | None = None
        self.jsonl.write_text("".join(json.dumps(r) + "\n" for r in rows))
        self.csv.unlink(missing_ok=True)
        for r in rows:
            self._write_csv(r)

    def _write_csv(self, row: dict[str, Any]) -> None:
        new = self._columns is None
        if new:
            self._columns = list(row)
        with open(self.csv, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self._columns, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow(row)

    def log(self, row: dict[str, Any]) -> None:
        row = {k: _scalar(v) for k, v in row.items()}
        with open(self.jsonl, "a") as f:
            f.write(json.dumps(row) + "\n")
        self._write_csv(row)
        for sink in self.sinks:
            sink.log(row)


def read_jsonl(path: str | Path) -> list[dict[str, Any]]:
    path = Path(path)
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
