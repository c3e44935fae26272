"""Build ``report.html``: one static page (data inlined, no server, no network) with its pictures beside it in
``report_files/``. Layout, sorting, filtering and the episode view live in ``template.html`` / ``report.js`` /
``report.css`` (vanilla JS); this module gathers the data and the pictures."""

from __future__ import annotations

import json
import logging
import math
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from etp_rl.report.failure import FAILURE_KINDS, failure_kind, start_distance
from etp_rl.report.load import EvalRun, load_run, run_names

__all__ = ["build_data", "choose_panorama_episodes", "write_report"]

log = logging.getLogger(__name__)

HERE = Path(__file__).parent
METRICS = (("SR", "success"), ("OSR", "oracle_success"), ("SPL", "spl"), ("nDTW", "ndtw"), ("SDTW", "sdtw"),
           ("NE", "distance_to_goal"), ("PL", "path_length"), ("steps", "num_steps"))
"""(label, episodes.jsonl / metrics.json key): the page's metric columns, in order."""


def _world(run: EvalRun) -> str:
    env = run.info.get("env")
    return {"house": "house", "r2r_graph": "graph"}.get(env, env or "unknown")


def choose_panorama_episodes(run: EvalRun, n: int) -> list[str]:
    """Up to ``n`` traced episode ids, in episode order round-robin over the failure kinds, so every kind has
    examples."""
    by_kind: dict[str, list[str]] = {k: [] for k in FAILURE_KINDS}
    for r in run.rows:
        t = run.traces.get(str(r["episode_id"]))
        if t is not None:
            by_kind[failure_kind(r, start_distance(r, t))].append(str(r["episode_id"]))
    out: list[str] = []
    while len(out) < n and any(by_kind.values()):
        for ids in by_kind.values():
            if ids and len(out) < n:
                out.append(ids.pop(0))
    return out


def _thin(points: list, n: int) -> list:
    """At most ``n`` of ``points``, evenly spaced, first and last kept."""
    if len(points) <= n:
        return points
    step = (len(points) - 1) / (n - 1)
    return [points[round(k * step)] for k in range(n)]


def _episode_entry(row: dict[str, Any], trace: dict[str, Any] | None) -> dict[str, Any]:
    e: dict[str, Any] = {"m": [row[k] for _, k in METRICS],
                         "kind": failure_kind(row, start_distance(row, trace))}
    if trace:
        e["path"] = [[p[0], p[2], p[3]] for p in trace["path"]]  # x, z, distance to goal
        e["steps"] = trace["steps"]
        e["stop"] = trace["called_stop"]
    return e


def _maps(runs: list[EvalRun], scenes: set[str], files: Path, world: str) -> dict[str, Any]:
    maps: dict[str, Any] = {}
    if world == "graph":
        from etp_rl.report.pictures import graph_map  # noqa: PLC0415
        from etp_rl.sim.mp3d.packed import scan_from_scene_id  # noqa: PLC0415

        for s in sorted(scenes):
            maps[s] = {"type": "graph", **graph_map(scan_from_scene_id(s))}
    elif world == "house" and runs[0].config:
        from etp_rl.report.pictures import house_map, house_sim  # noqa: PLC0415

        sim = house_sim(runs[0].config)
        for k, s in enumerate(sorted(scenes)):
            name = f"map_{k}.png"
            extent = house_map(sim, s, files / name)
            maps[s] = {"type": "image", "src": f"{files.name}/{name}", "extent": extent}
    return maps


def build_data(runs: list[EvalRun], files: Path, *, panoramas: int = 24) -> dict[str, Any]:
    """Everything the page shows, as one JSON-able dict; writes the pictures into ``files``."""
    world = _world(runs[0])
    order: list[str] = []
    episodes: dict[str, dict[str, Any]] = {}
    for ri, run in enumerate(runs):
        for r in run.rows:
            eid = str(r["episode_id"])
            tr = run.traces.get(eid)
            if eid not in episodes:
                order.append(eid)
                episodes[eid] = {"id": eid, "scene": r.get("scene_id"), "runs": [None] * len(runs)}
            ep = episodes[eid]
            if tr is not None and "instr" not in ep:
                ep.update(instr=tr["instruction"], d0=tr["start_distance"], goal=tr["goal"],
                          ref=_thin([[p[0], p[2]] for p in tr["reference"]], 60))
            ep["runs"][ri] = _episode_entry(r, tr)
    pano_note = None
    if world == "house" and runs[0].config and panoramas > 0:
        from etp_rl.report.pictures import house_sim, panorama_strip  # noqa: PLC0415

        sim = house_sim(runs[0].config)
        chosen = choose_panorama_episodes(runs[0], panoramas)
        for ri, run in enumerate(runs):
            for eid in chosen:
                tr = run.traces.get(eid)
                if tr is None:
                    continue
                name = f"pano_{ri}_{eid}.jpg"
                panorama_strip(sim, tr["scene_id"], tr["steps"], files / name)
                episodes[eid]["runs"][ri]["pano"] = f"{files.name}/{name}"
        pano_note = f"panorama strips for {len(chosen)} episodes (report option panoramas={panoramas})"
    elif world == "graph":
        pano_note = "no panoramas: the MP3D graph world has no images (geometric or precomputed features)"
    scenes = {e["scene"] for e in episodes.values() if e.get("scene") and e.get("instr") is not None}
    return {
        "generated": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "world": world, "kinds": FAILURE_KINDS, "metrics": [label for label, _ in METRICS],
        "metric_keys": [k for _, k in METRICS], "panorama_note": pano_note,
        "runs": [{"name": r.name, "folder": str(r.folder), "info": r.info, "metrics": r.metrics,
                  "config": r.config, "traced": bool(r.traces)} for r in runs],
        "maps": _maps(runs, scenes, files, world),
        "episodes": [episodes[e] for e in order],
    }


def _finite(x: Any) -> Any:
    """``x`` with every NaN / infinity (an unreachable goal's distance, an empty run's mean) as None: JSON has
    neither."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    return x


def _inline(data: dict[str, Any]) -> str:
    """JSON safe inside a ``<script>`` element."""
    return json.dumps(_finite(data), separators=(",", ":"), allow_nan=False).replace("</", "<\\/")


def write_report(folders: list[str | Path], *, out: str | Path | None = None, names: list[str] | None = None,
                 panoramas: int = 24) -> Path:
    """Write the page for eval ``folders`` (the first is the baseline of the paired view) and return its path:
    ``<first folder>/report.html`` for one folder, ``<first folder>/compare.html`` for several, or ``out``."""
    folders = [Path(f) for f in folders]
    if not folders:
        raise ValueError("write_report: give at least one stage=eval folder")
    default = run_names(folders)
    names = [n or d for n, d in zip(names or [None] * len(folders), default)]
    runs = [load_run(f, n) for f, n in zip(folders, names)]
    out = Path(out) if out else folders[0] / ("report.html" if len(folders) == 1 else "compare.html")
    files = out.parent / f"{out.stem}_files"
    files.mkdir(parents=True, exist_ok=True)
    for old in files.glob("*"):
        old.unlink()
    data = build_data(runs, files, panoramas=panoramas)
    page = (HERE / "template.html").read_text()
    page = page.replace("/*CSS*/", (HERE / "report.css").read_text())
    page = page.replace("/*JS*/", (HERE / "report.js").read_text())
    title = runs[0].name if len(runs) == 1 else " vs ".join(r.name for r in runs)
    page = page.replace("{{TITLE}}", title.replace("&", "&amp;").replace("<", "&lt;"))
    page = page.replace("/*DATA*/null", _inline(data))
    tmp = out.with_suffix(".html.tmp")
    tmp.write_text(page)
    tmp.replace(out)
    log.info("report: %s (%d episodes, %.1f MB with pictures)", out, len(data["episodes"]),
             (out.stat().st_size + sum(f.stat().st_size for f in files.iterdir())) / 1e6)
    return out
