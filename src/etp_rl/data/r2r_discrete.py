"""Discrete R2R (Matterport3DSimulator format) reader and writer: ``R2R_{split}.json``.

A JSON list with one entry per path (``docs/data.md`` "Formats"): ``path_id`` int, ``scan`` str, ``path`` list of
viewpoint ids, ``heading`` float (radians, clockwise from +y in MP3D), ``distance`` float metres (absent in
test), ``instructions`` list of str. Any other key (e.g. ``instr_encodings`` in the encoded variants) is kept in
``R2RPath.extra``. The reader validates everything and returns all paths or raises
:class:`~etp_rl.data.errors.EpisodeFormatError` naming the file, the ``path_id`` and the field.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from etp_rl.data.errors import EpisodeFormatError, UnknownSplitError

__all__ = ["R2R_SPLITS", "R2RPath", "load_r2r", "load_r2r_split", "save_r2r"]

R2R_SPLITS = ("train", "val_seen", "val_unseen", "test")
_KEYS = ("path_id", "scan", "path", "heading", "distance", "instructions")


@dataclass(frozen=True)
class R2RPath:
    """One R2R path with its instructions (each instruction spawns one R2R-CE episode)."""

    path_id: int
    scan: str
    path: tuple[str, ...]  # viewpoint ids = connectivity image_ids; test: the start viewpoint only
    heading: float  # radians, clockwise from +y (MP3D); Habitat yaw = 2π − heading
    instructions: tuple[str, ...]
    distance: float | None = None  # metres along the path; None in the test split
    extra: dict[str, Any] = field(default_factory=dict)


def _err(file: Path | None, pid: Any, fld: str, reason: str) -> EpisodeFormatError:
    return EpisodeFormatError(reason, file=file, episode_id=pid, field=fld)


def _parse(raw: Any, file: Path | None) -> list[R2RPath]:
    if type(raw) is not list:
        raise _err(file, None, "<top level>", f"expected a list of paths, got {type(raw).__name__}")
    out: list[R2RPath] = []
    seen: set[int] = set()
    for i, e in enumerate(raw):
        pid: Any = f"<#{i}>"
        if type(e) is not dict:
            raise _err(file, pid, "<entry>", f"expected an object, got {type(e).__name__}")
        if type(e.get("path_id")) is int:
            pid = e["path_id"]
        for k in ("path_id", "scan", "path", "heading", "instructions"):
            if k not in e:
                raise _err(file, pid, k, "missing field")
        if type(e["path_id"]) is not int:
            raise _err(file, pid, "path_id", f"expected an int, got {type(e['path_id']).__name__}")
        if pid in seen:
            raise _err(file, pid, "path_id", "duplicate path_id")
        seen.add(pid)
        if type(e["scan"]) is not str:
            raise _err(file, pid, "scan", f"expected a string, got {type(e['scan']).__name__}")
        path = e["path"]
        if type(path) is not list or not path or not all(type(v) is str for v in path):
            raise _err(file, pid, "path", "expected a non-empty list of viewpoint id strings")
        h = e["heading"]
        if type(h) not in (int, float) or not math.isfinite(h):
            raise _err(file, pid, "heading", f"expected a finite number, got {h!r:.40}")
        d = e.get("distance")
        if d is not None and (type(d) not in (int, float) or not math.isfinite(d) or d < 0):
            raise _err(file, pid, "distance", f"expected a finite non-negative number, got {d!r:.40}")
        ins = e["instructions"]
        if type(ins) is not list or not all(type(s) is str for s in ins):
            raise _err(file, pid, "instructions", "expected a list of strings")
        extra = {k: v for k, v in e.items() if k not in _KEYS}
        out.append(
            R2RPath(
                path_id=pid,
                scan=e["scan"],
                path=tuple(path),
                heading=float(h),
                instructions=tuple(ins),
                distance=None if d is None else float(d),
                extra=extra,
            )
        )
    return out


def load_r2r(path: str | Path) -> list[R2RPath]:
    """Read and validate a discrete R2R file; returns every path in file order or raises.

    Raises:
        FileNotFoundError: no such file.
        EpisodeFormatError: malformed/truncated JSON, missing field, wrong type, duplicate ``path_id``.
    """
    path = Path(path)
    try:
        raw = json.loads(path.read_bytes())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise EpisodeFormatError(f"malformed or truncated JSON ({e})", file=path) from e
    return _parse(raw, path)


def save_r2r(path: str | Path, paths: list[R2RPath]) -> Path:
    """Write paths in the R2R JSON format (``distance`` omitted where ``None``); ``load_r2r`` reads it back exactly."""
    path = Path(path)
    obj = []
    for p in paths:
        e: dict[str, Any] = {"path_id": p.path_id, "scan": p.scan, "path": list(p.path), "heading": p.heading}
        if p.distance is not None:
            e["distance"] = p.distance
        e["instructions"] = list(p.instructions)
        e.update(p.extra)
        obj.append(e)
    _parse(obj, path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, allow_nan=False))
    return path


def load_r2r_split(root: str | Path, split: str) -> list[R2RPath]:
    """Read ``<root>/R2R_{split}.json`` (``root`` e.g. ``data_root() / "r2r"``); unknown split → error listing them."""
    if split not in R2R_SPLITS:
        raise UnknownSplitError(f"unknown R2R split {split!r}; known splits: {', '.join(R2R_SPLITS)}", file=root)
    return load_r2r(Path(root) / f"R2R_{split}.json")
