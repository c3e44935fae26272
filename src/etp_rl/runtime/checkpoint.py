"""Atomic checkpoints with model, optimiser, scheduler and RNG state, resume discovery and retention.

A checkpoint is written to ``<name>.tmp`` then renamed, so a run killed mid-write never leaves a half file.
``latest_checkpoint(dir)`` finds the newest ``ckpt_*.pt`` (by the iteration in its name);
``iteration_checkpoints(dir)`` lists them newest first (resume falls back along it past an unreadable file) and
``prune_checkpoints(dir, keep_last)`` deletes all but the newest ``keep_last`` (``best.pt`` is never touched).
"""

from __future__ import annotations

import os
import random
import re
from pathlib import Path
from typing import Any

import numpy as np
import torch

from etp_rl.runtime.device import to_cpu

__all__ = ["CheckpointError", "save_checkpoint", "load_checkpoint", "latest_checkpoint", "iteration_checkpoints",
           "prune_checkpoints", "rng_state", "set_rng_state"]

_CKPT_RE = re.compile(r"ckpt_(\d+)\.pt$")


class CheckpointError(RuntimeError):
    """A checkpoint file exists but cannot be read (truncated, garbage, not a ``save_checkpoint`` dict)."""


def rng_state() -> dict[str, Any]:
    """The python, numpy and torch global RNG states (and the CUDA ones, where there is a GPU)."""
    state = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore ``rng_state()``; CUDA states are restored where this machine has as many GPUs (a run resumed on
    another device keeps its CPU streams)."""
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])
    cuda = state.get("cuda")
    if cuda is not None and torch.cuda.is_available() and len(cuda) == torch.cuda.device_count():
        torch.cuda.set_rng_state_all(cuda)


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` (state dicts, iteration, RNG state, ...) atomically to ``path``, every tensor moved to
    the CPU first (a checkpoint holds no device; ``load_checkpoint`` maps it to the CPU)."""
    payload = to_cpu(payload)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(payload, tmp)
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load a checkpoint written by ``save_checkpoint``.

    Raises ``FileNotFoundError`` when it is missing and ``CheckpointError`` (naming the file) when it cannot be read.
    """
    path = Path(path)
    if path.is_dir():
        found = latest_checkpoint(path)
        if found is None:
            raise FileNotFoundError(f"no checkpoint (ckpt_*.pt or best.pt) in run directory {path}")
        path = found
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as err:  # truncated zip, garbage bytes, unpickling errors: all mean "not a checkpoint"
        raise CheckpointError(f"checkpoint {path} ({path.stat().st_size} bytes) cannot be read, it is truncated "
                              f"or not a torch checkpoint: {type(err).__name__}: {err}") from err
    if not isinstance(ckpt, dict):
        raise CheckpointError(f"checkpoint {path} holds a {type(ckpt).__name__}, not a save_checkpoint dict")
    return ckpt


def iteration_checkpoints(directory: str | Path) -> list[Path]:
    """The ``ckpt_<iter>.pt`` files of ``directory``, newest (highest iteration) first."""
    d = Path(directory)
    found = [(int(m.group(1)), p) for p in d.glob("ckpt_*.pt") if (m := _CKPT_RE.search(p.name))] if d.is_dir() else []
    return [p for _, p in sorted(found, reverse=True)]


def latest_checkpoint(directory: str | Path) -> Path | None:
    """Newest ``ckpt_<iter>.pt`` in ``directory`` (also looks in ``directory/checkpoints``), else ``best.pt``."""
    directory = Path(directory)
    for d in (directory / "checkpoints", directory):
        if not d.is_dir():
            continue
        found = iteration_checkpoints(d)
        if found:
            return found[0]
        if (d / "best.pt").is_file():
            return d / "best.pt"
    return None


def prune_checkpoints(directory: str | Path, keep_last: int) -> list[Path]:
    """Delete every ``ckpt_<iter>.pt`` of ``directory`` but the newest ``keep_last``; returns the deleted files."""
    if keep_last < 1:
        raise ValueError(f"keep_last must be >= 1 (the latest checkpoint is what resume needs), got {keep_last}")
    old = iteration_checkpoints(directory)[keep_last:]
    for p in old:
        p.unlink(missing_ok=True)
    return old
