"""Run bookkeeping shared by every stage: run folders, metrics logs, atomic checkpoints, RNG state, plots."""

from __future__ import annotations

from .checkpoint import latest_checkpoint, load_checkpoint, rng_state, save_checkpoint, set_rng_state
from .cpu_memory import keep_freed_cpu_memory
from .metrics_log import MetricsLogger, read_jsonl
from .optim import lr_multiplier, make_optimizer, make_scheduler
from .plots import plot_curves
from .seeding import seed_everything

__all__ = [
    "keep_freed_cpu_memory",
    "MetricsLogger",
    "latest_checkpoint",
    "load_checkpoint",
    "lr_multiplier",
    "make_optimizer",
    "make_scheduler",
    "plot_curves",
    "read_jsonl",
    "rng_state",
    "save_checkpoint",
    "seed_everything",
    "set_rng_state",
]
