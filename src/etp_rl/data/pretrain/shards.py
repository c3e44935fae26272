"""Compact sharded on-disk format of a pretraining set: flat ``.npy`` columns + offsets, memory-mapped.

Layout of ``<root>/``::

    manifest.json                  counts, sources, scenes, shard list, token dtype, tokenizer
    shard_00000/                   one folder per shard (``shard_size`` records)
        tok.npy   [T] uint16|int32  all instruction ids, concatenated;  tok_off.npy  [n+1] int64
        text.npy  [C] uint8         UTF-8 instructions, concatenated;    text_off.npy [n+1] int64
        tid.npy   [C'] uint8        UTF-8 trajectory ids;                tid_off.npy  [n+1] int64
        path.npy  [P, 3] float32    all viewpoints;                      path_off.npy [n+1] int64
        nodes.npy [P] int32         graph node id per viewpoint, -1 where none
        task.npy [n] uint8 · source.npy [n] uint8 · scene.npy [n] int32 (manifest index) · yaw.npy [n] float32

A writer holds at most one shard in RAM; a reader ``np.load(..., mmap_mode="r")``s the columns, so reading
touches only the pages it needs and a million records never have to fit in memory.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .record import PretrainRecord

__all__ = ["ShardWriter", "Shard", "COLUMNS"]

COLUMNS = ("tok", "tok_off", "text", "text_off", "tid", "tid_off", "path", "path_off", "nodes", "task", "source",
           "scene", "yaw")


class ShardWriter:
    """Accumulates records of one shard, then writes its columns (``flush``)."""

    def __init__(self, folder: str | Path, token_dtype: np.dtype) -> None:
        self.folder = Path(folder)
        self.token_dtype = np.dtype(token_dtype)
        self._tok: list[np.ndarray] = []
        self._text: list[bytes] = []
        self._tid: list[bytes] = []
        self._path: list[np.ndarray] = []
        self._nodes: list[np.ndarray] = []
        self._task: list[int] = []
        self._source: list[int] = []
        self._scene: list[int] = []
        self._yaw: list[float] = []

    def __len__(self) -> int:
        return len(self._task)

    def add(self, r: PretrainRecord, source_idx: int, scene_idx: int) -> None:
        tok = np.asarray(r.tokens)
        if tok.ndim != 1 or tok.size == 0:
            raise ValueError(f"record {r.traj_id} ({r.source}): tokens must be a non-empty 1-D array")
        if tok.min() < 0 or tok.max() > np.iinfo(self.token_dtype).max:
            raise ValueError(f"record {r.traj_id} ({r.source}): token ids out of range for {self.token_dtype}")
        path = np.asarray(r.path, dtype=np.float32)
        if path.ndim != 2 or path.shape[1] != 3 or path.shape[0] < 1:
            raise ValueError(f"record {r.traj_id} ({r.source}): path must be [n>=1, 3], got {path.shape}")
        if not np.isfinite(path).all():
            raise ValueError(f"record {r.traj_id} ({r.source}): non-finite path")
        nodes = (np.full(path.shape[0], -1, np.int32) if r.nodes is None else np.asarray(r.nodes, np.int32))
        if nodes.shape != (path.shape[0],):
            raise ValueError(f"record {r.traj_id} ({r.source}): nodes {nodes.shape} do not match path {path.shape}")
        if not 1 <= int(r.task_id) <= 255:
            raise ValueError(f"record {r.traj_id} ({r.source}): task_id must be in 1..255, got {r.task_id}")
        self._tok.append(tok.astype(self.token_dtype))
        self._text.append(r.instruction.encode())
        self._tid.append(str(r.traj_id).encode())
        self._path.append(path)
        self._nodes.append(nodes)
        self._task.append(int(r.task_id))
        self._source.append(source_idx)
        self._scene.append(scene_idx)
        self._yaw.append(float(r.start_yaw))

    @staticmethod
    def _offsets(lengths: list[int]) -> np.ndarray:
        return np.concatenate([[0], np.cumsum(lengths, dtype=np.int64)]).astype(np.int64)

    def flush(self) -> int:
        """Write the shard's columns; returns the record count."""
        self.folder.mkdir(parents=True, exist_ok=True)
        cols = {
            "tok": np.concatenate(self._tok),
            "tok_off": self._offsets([len(t) for t in self._tok]),
            "text": np.frombuffer(b"".join(self._text), dtype=np.uint8),
            "text_off": self._offsets([len(t) for t in self._text]),
            "tid": np.frombuffer(b"".join(self._tid), dtype=np.uint8),
            "tid_off": self._offsets([len(t) for t in self._tid]),
            "path": np.concatenate(self._path),
            "path_off": self._offsets([len(p) for p in self._path]),
            "nodes": np.concatenate(self._nodes),
            "task": np.asarray(self._task, np.uint8),
            "source": np.asarray(self._source, np.uint8),
            "scene": np.asarray(self._scene, np.int32),
            "yaw": np.asarray(self._yaw, np.float32),
        }
        for k, v in cols.items():
            np.save(self.folder / f"{k}.npy", v)
        return len(self)


class Shard:
    """Memory-mapped read access to one shard folder."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        missing = [c for c in COLUMNS if not (self.folder / f"{c}.npy").exists()]
        if missing:
            raise FileNotFoundError(f"shard {self.folder} is incomplete: missing {', '.join(missing)}")
        self.cols = {c: np.load(self.folder / f"{c}.npy", mmap_mode="r") for c in COLUMNS}
        self.n = int(self.cols["task"].shape[0])

    def __len__(self) -> int:
        return self.n

    def _span(self, name: str, i: int) -> np.ndarray:
        off = self.cols[f"{name}_off"]
        return self.cols[name][int(off[i]) : int(off[i + 1])]

    def tokens(self, i: int) -> np.ndarray:
        """``[L]`` int32 ids of record ``i`` (a copy, safe to keep)."""
        return np.array(self._span("tok", i), dtype=np.int32)

    def record(self, i: int, sources: list[str], scenes: list[str]) -> PretrainRecord:
        c = self.cols
        nodes = np.array(self._span_nodes(i), dtype=np.int32)
        return PretrainRecord(
            traj_id=bytes(self._span("tid", i)).decode(),
            scene_id=scenes[int(c["scene"][i])],
            task_id=int(c["task"][i]),
            source=sources[int(c["source"][i])],
            instruction=bytes(self._span("text", i)).decode(),
            tokens=self.tokens(i),
            path=np.array(self._span("path", i), dtype=np.float32),
            start_yaw=float(c["yaw"][i]),
            nodes=None if (nodes < 0).all() else nodes,
        )

    def _span_nodes(self, i: int) -> np.ndarray:
        off = self.cols["path_off"]
        return self.cols["nodes"][int(off[i]) : int(off[i + 1])]
