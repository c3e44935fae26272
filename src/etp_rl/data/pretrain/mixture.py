"""Build a multi-source pretraining set: mix sources by ratio, tag task ids, write shards in one pass.

Sources are *streams*: a factory returning a fresh iterator of :class:`PretrainRecord` (so a source shorter
than its share is cycled again, and nothing is ever materialised). The mixture is exact: source ``s`` gets
``round(ratio_s / sum(ratios) * total)`` records (largest remainders), interleaved in a seeded random order,
so each shard holds the same mixture. Only one shard is in RAM at a time.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator

import numpy as np

from .record import PretrainRecord
from .shards import ShardWriter

__all__ = ["SourceSpec", "mixture_counts", "build_pretrain_set", "MANIFEST", "FORMAT_VERSION"]

log = logging.getLogger(__name__)
MANIFEST = "manifest.json"
FORMAT_VERSION = 1


@dataclass
class SourceSpec:
    """One source of the mixture.

    Attributes:
        name: source name, stored per record (e.g. ``"r2r"``, ``"prevalent"``, ``"gemini"``, ``"rxr"``).
        task_id: task id written on every record of this source (overrides the record's own).
        ratio: relative share of the output (normalised over all sources).
        records: factory returning a fresh iterator over the source's records.
        max_cycles: how many passes over a short source are allowed to fill its share (1 = no repeats).
    """

    name: str
    task_id: int
    ratio: float
    records: Callable[[], Iterable[PretrainRecord]] = field(repr=False)
    max_cycles: int = 100


def mixture_counts(ratios: list[float], total: int) -> list[int]:
    """Exact integer shares of ``total`` by largest remainders.

    Examples:
        >>> mixture_counts([1, 1, 1], 10)
        [4, 3, 3]
    """
    r = np.asarray(ratios, dtype=np.float64)
    if r.ndim != 1 or r.size == 0 or (r < 0).any() or r.sum() <= 0:
        raise ValueError(f"ratios must be non-negative with a positive sum, got {ratios}")
    exact = r / r.sum() * total
    base = np.floor(exact).astype(np.int64)
    rest = int(total - base.sum())
    order = np.argsort(-(exact - base), kind="stable")
    base[order[:rest]] += 1
    return [int(x) for x in base]


def _cycled(spec: SourceSpec, need: int) -> Iterator[PretrainRecord]:
    given, cycles = 0, 0
    while given < need:
        cycles += 1
        if cycles > spec.max_cycles:
            raise ValueError(
                f"source {spec.name!r}: {given} records after {spec.max_cycles} passes, {need} needed; "
                "raise max_cycles or lower its ratio"
            )
        n_this = 0
        for r in spec.records():
            yield r
            n_this += 1
            given += 1
            if given == need:
                return
        if n_this == 0:
            raise ValueError(f"source {spec.name!r} yielded no records")
    if cycles > 1:
        log.info("source %s cycled %d times to fill %d records", spec.name, cycles, need)


def build_pretrain_set(
    sources: list[SourceSpec],
    out_dir: str | Path,
    *,
    total: int,
    shard_size: int = 16384,
    seed: int = 0,
    tokenizer_name: str = "bert-base-uncased",
    vocab_size: int = 30522,
) -> dict:
    """Write a mixed pretraining set to ``out_dir`` (must be empty or absent); returns the manifest.

    Args:
        sources: the mixture (names must be unique).
        out_dir: output folder.
        total: records to write.
        shard_size: records per shard.
        seed: seeds the interleaving order.
        tokenizer_name: recorded in the manifest (the records carry their ids).
        vocab_size: ids must be below it; picks uint16 storage when it fits.
    """
    out = Path(out_dir)
    if out.exists() and any(out.iterdir()):
        raise FileExistsError(f"pretraining set folder {out} is not empty")
    names = [s.name for s in sources]
    if len(set(names)) != len(names):
        raise ValueError(f"source names must be unique, got {names}")
    if not 0 < len(sources) <= 255:
        raise ValueError(f"need 1..255 sources, got {len(sources)}")
    counts = mixture_counts([s.ratio for s in sources], total)
    token_dtype = np.uint16 if vocab_size <= 65536 else np.int32
    order = np.random.default_rng(seed).permutation(np.repeat(np.arange(len(sources), dtype=np.uint8), counts))
    streams = [_cycled(s, c) for s, c in zip(sources, counts, strict=True)]
    scenes: dict[str, int] = {}
    shards: list[dict] = []
    t0 = time.perf_counter()
    for start in range(0, total, shard_size):
        w = ShardWriter(out / f"shard_{len(shards):05d}", token_dtype)
        for s in order[start : start + shard_size]:
            spec = sources[int(s)]
            rec = next(streams[int(s)])
            if int(np.max(rec.tokens)) >= vocab_size:
                raise ValueError(f"source {spec.name!r} record {rec.traj_id}: token id >= vocab_size {vocab_size}")
            if rec.task_id != spec.task_id or rec.source != spec.name:
                rec = PretrainRecord(**{**rec.__dict__, "task_id": spec.task_id, "source": spec.name})
            w.add(rec, int(s), scenes.setdefault(rec.scene_id, len(scenes)))
        shards.append({"dir": w.folder.name, "n": w.flush()})
    for st in streams:  # every stream stopped exactly at its count; close the generators
        st.close()
    manifest = {
        "format_version": FORMAT_VERSION,
        "n": int(total),
        "seed": int(seed),
        "tokenizer": tokenizer_name,
        "vocab_size": int(vocab_size),
        "token_dtype": np.dtype(token_dtype).name,
        "sources": [
            {"name": s.name, "task_id": int(s.task_id), "ratio": float(s.ratio), "count": c}
            for s, c in zip(sources, counts, strict=True)
        ],
        "scenes": list(scenes),
        "shards": shards,
    }
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / (MANIFEST + ".tmp")
    tmp.write_text(json.dumps(manifest, indent=1))
    tmp.replace(out / MANIFEST)  # the manifest appears last: a set without one is an interrupted build
    log.info("wrote %d records in %d shards to %s (%.1fs)", total, len(shards), out, time.perf_counter() - t0)
    return manifest
