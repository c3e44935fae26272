"""Run bookkeeping shared by every stage: run-folder locks, metrics logs, atomic checkpoints, RNG state, plots."""

from __future__ import annotations

from .checkpoint import (
    CheckpointError, iteration_checkpoints, latest_checkpoint, load_checkpoint, prune_checkpoints, rng_state,
    save_checkpoint, set_rng_state,
)
from .cpu_memory import keep_freed_cpu_memory
from .metrics_log import MetricsLogger, read_jsonl
from .optim import lr_multiplier, make_optimizer, make_scheduler
from .plots import plot_curves
from .run_lock import RunFolderLocked, lock_run_folder, release_run_locks
from .seeding import seed_everything

__all__ = [
    "CheckpointError",
    "keep_freed_cpu_memory",
    "MetricsLogger",
    "RunFolderLocked",
    "iteration_checkpoints",
    "latest_checkpoint",
    "load_checkpoint",
    "lock_run_folder",
    "lr_multiplier",
    "make_optimizer",
    "make_scheduler",
    "plot_curves",
    "prune_checkpoints",
    "read_jsonl",
    "release_run_locks",
    "rng_state",
    "save_checkpoint",
    "seed_everything",
    "set_rng_state",
]
