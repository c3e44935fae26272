"""Sources for the pretraining mixture: from episode files, from in-memory episodes, and from config."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator

import numpy as np

from ..episode import VLNEpisode
from .mixture import SourceSpec
from .record import PretrainRecord

__all__ = ["episode_records", "episodes_source", "SourceConfig", "PretrainSetConfig", "sources_from_config"]


def _yaw(q) -> float:
    x, y, z, w = q  # yaw-only quaternion about +y, [x, y, z, w]
    return float(2.0 * np.arctan2(y, w))


def episode_records(
    episodes: Iterable[VLNEpisode],
    *,
    source: str,
    task_id: int | None = None,
    tokenize: Callable[[list[str]], list[tuple[int, ...]]] | None = None,
    batch: int = 512,
) -> Iterator[PretrainRecord]:
    """Turn episodes into records, tokenising in batches (default: bert-base-uncased, max 80 ids).

    The path is ``reference_path`` (or start -> goal where absent); ``task_id`` defaults to the episode's.
    """
    if tokenize is None:
        from ..r2r_graph import tokenize as tokenize  # noqa: PLC0415 (loads the tokenizer once, lazily)
    buf: list[VLNEpisode] = []

    def emit(eps: list[VLNEpisode]) -> Iterator[PretrainRecord]:
        ids = tokenize([e.instruction.instruction_text for e in eps])
        for e, t in zip(eps, ids, strict=True):
            path = e.reference_path or ((e.start_position,) + ((e.goals[0].position,) if e.goals else ()))
            yield PretrainRecord(
                traj_id=str(e.trajectory_id), scene_id=e.scan, task_id=int(task_id or e.task_id), source=source,
                instruction=e.instruction.instruction_text, tokens=np.asarray(t, np.int32),
                path=np.asarray(path, np.float32), start_yaw=_yaw(e.start_rotation))

    for e in episodes:
        buf.append(e)
        if len(buf) == batch:
            yield from emit(buf)
            buf = []
    if buf:
        yield from emit(buf)


def episodes_source(name: str, path: str | Path, task_id: int, ratio: float, **kw) -> SourceSpec:
    """A :class:`SourceSpec` reading an R2R-CE/RxR-CE episode file (re-read on each pass)."""
    from ..vlnce_files import load_episodes

    tok = kw.pop("tokenize", None)
    return SourceSpec(
        name=name, task_id=task_id, ratio=ratio,
        records=lambda: episode_records(load_episodes(path).episodes, source=name, task_id=task_id, tokenize=tok),
        **kw,
    )


@dataclass
class SourceConfig:
    """One mixture entry of the config (``pretrain_data.sources``)."""

    name: str
    """source name stored per record, e.g. r2r, prevalent, gemini, rxr."""
    path: str
    """episode file (``.json.gz``) of the source."""
    task_id: int = 1
    """1 R2R-style, 2 RxR-style, 3 augmented / LLM-annotated (docs/architecture.md §4.7)."""
    ratio: float = 1.0
    """relative share of the mixture."""
    max_cycles: int = 100
    """passes allowed over a short source to fill its share."""


@dataclass
class PretrainSetConfig:
    """A pretraining mixture (Hydra/dict friendly)."""

    sources: list[SourceConfig] = field(default_factory=list)
    total: int = 10000
    """records to write."""
    shard_size: int = 16384
    """records per shard (one shard is in RAM while building)."""
    seed: int = 0
    """seeds the interleaving."""

    @classmethod
    def from_dict(cls, d) -> PretrainSetConfig:
        d = dict(d)
        d["sources"] = [s if isinstance(s, SourceConfig) else SourceConfig(**dict(s)) for s in d.get("sources", [])]
        return cls(**d)


def sources_from_config(cfg: PretrainSetConfig, **kw) -> list[SourceSpec]:
    """The :class:`SourceSpec` list of a config (episode files read lazily, once per pass)."""
    if not cfg.sources:
        raise ValueError("pretrain_data.sources is empty: list at least one {name, path, task_id, ratio}")
    return [episodes_source(s.name, s.path, s.task_id, s.ratio, max_cycles=s.max_cycles, **kw) for s in cfg.sources]
