"""Read a pretraining set written by :func:`build_pretrain_set`: random access, streaming, padded batches."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np
import torch

from .mixture import FORMAT_VERSION, MANIFEST
from .record import PretrainRecord
from .shards import Shard

__all__ = ["PretrainSet"]


class PretrainSet(torch.utils.data.Dataset):
    """Memory-mapped, map-style dataset over all shards (usable with a torch ``DataLoader``).

    Examples:
        >>> ds = PretrainSet("runs/pretrain_set")  # doctest: +SKIP
        >>> batch = ds.batch([0, 1, 2], max_len=80)  # input_ids [3, L], attention_mask, task_id [3]
    """

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        mf = self.root / MANIFEST
        if not mf.exists():
            raise FileNotFoundError(f"{mf} not found: not a pretraining set, or its build was interrupted")
        self.manifest = json.loads(mf.read_text())
        if self.manifest.get("format_version") != FORMAT_VERSION:
            raise ValueError(f"{mf}: format_version {self.manifest.get('format_version')} != {FORMAT_VERSION}")
        self.sources = [s["name"] for s in self.manifest["sources"]]
        self.scenes = list(self.manifest["scenes"])
        self.shards = [Shard(self.root / s["dir"]) for s in self.manifest["shards"]]
        sizes = [len(s) for s in self.shards]
        for s, meta in zip(self.shards, self.manifest["shards"], strict=True):
            if len(s) != meta["n"]:
                raise ValueError(f"shard {s.folder}: {len(s)} records, manifest says {meta['n']}")
        self._starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)

    def __len__(self) -> int:
        return int(self._starts[-1])

    def _locate(self, i: int) -> tuple[Shard, int]:
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"index {i} out of range for a pretraining set of {n}")
        i %= n
        k = int(np.searchsorted(self._starts, i, side="right") - 1)
        return self.shards[k], i - int(self._starts[k])

    def __getitem__(self, i: int) -> PretrainRecord:
        shard, j = self._locate(int(i))
        return shard.record(j, self.sources, self.scenes)

    def __iter__(self) -> Iterator[PretrainRecord]:
        """Stream every record in order, one shard at a time."""
        for shard in self.shards:
            for j in range(len(shard)):
                yield shard.record(j, self.sources, self.scenes)

    def task_ids(self) -> np.ndarray:
        """``[N]`` uint8 task id of every record."""
        return np.concatenate([np.asarray(s.cols["task"]) for s in self.shards])

    def source_ids(self) -> np.ndarray:
        """``[N]`` uint8 index into :attr:`sources` of every record."""
        return np.concatenate([np.asarray(s.cols["source"]) for s in self.shards])

    def batch(self, indices: Sequence[int], max_len: int = 80, pad_id: int = 0) -> dict[str, torch.Tensor]:
        """Padded token batch: ``input_ids`` [B, L] long, ``attention_mask`` [B, L] bool, ``task_id`` [B] long.

        ``L`` = the longest instruction in the batch, capped at ``max_len`` (longer ones keep their first
        ``max_len - 1`` ids and end with their last id, the [SEP]).
        """
        toks, tasks = [], []
        for i in indices:
            shard, j = self._locate(int(i))
            t = shard.tokens(j)
            if len(t) > max_len:
                t = np.concatenate([t[: max_len - 1], t[-1:]])
            toks.append(t)
            tasks.append(int(shard.cols["task"][j]))
        length = max(len(t) for t in toks)
        ids = np.full((len(toks), length), pad_id, dtype=np.int64)
        mask = np.zeros((len(toks), length), dtype=bool)
        for b, t in enumerate(toks):
            ids[b, : len(t)] = t
            mask[b, : len(t)] = True
        return {"input_ids": torch.from_numpy(ids), "attention_mask": torch.from_numpy(mask),
                "task_id": torch.tensor(tasks, dtype=torch.long)}
