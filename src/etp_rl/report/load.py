"""Read ``stage=eval`` folders: metrics, info, config, per-episode rows and traces."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from etp_rl.runtime import read_jsonl

__all__ = ["EvalRun", "load_run", "run_names"]


@dataclass
class EvalRun:
    """One evaluation folder; ``traces`` keyed by ``str(episode_id)`` (empty without ``trace.jsonl``)."""

    name: str
    folder: Path
    metrics: dict[str, float]
    info: dict[str, Any]
    config: str
    rows: list[dict[str, Any]]
    traces: dict[str, dict[str, Any]] = field(default_factory=dict)


def load_run(folder: str | Path, name: str | None = None) -> EvalRun:
    """Load ``folder``; raises ``FileNotFoundError`` naming the missing file of a non-eval folder."""
    folder = Path(folder)
    for f in ("episodes.jsonl", "metrics.json"):
        if not (folder / f).is_file():
            raise FileNotFoundError(f"{folder / f} not found: a report needs a stage=eval folder "
                                    "(episodes.jsonl, metrics.json, info.json)")
    info_f = folder / "info.json"
    # the run's config: the folder's, else its parent's (stage=pipeline evaluates into <run>/eval_<stage>/)
    cfg_f = next((f for f in (folder / "config.yaml", folder.parent / "config.yaml") if f.is_file()),
                 folder / "config.yaml")
    return EvalRun(
        name=name or folder.name, folder=folder,
        metrics=json.loads((folder / "metrics.json").read_text()),
        info=json.loads(info_f.read_text()) if info_f.is_file() else {},
        config=cfg_f.read_text() if cfg_f.is_file() else "",
        rows=read_jsonl(folder / "episodes.jsonl"),
        traces={str(t["episode_id"]): t for t in read_jsonl(folder / "trace.jsonl")},
    )


def run_names(folders: list[Path]) -> list[str]:
    """The shortest path suffixes telling folders apart: ``[x/a/eval, x/b/eval]`` -> ``[a/eval, b/eval]``."""
    parts = [f.resolve().parts for f in folders]
    for k in range(1, max(len(p) for p in parts) + 1):
        names = ["/".join(p[-k:]) for p in parts]
        if len(set(names)) == len(names):
            return names
    return [str(f) for f in folders]
