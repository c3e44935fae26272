"""The root keys of the config (``conf/config.yaml``): what every stage reads besides its own group."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["RunConfig"]


@dataclass
class RunConfig:
    seed: int = 0
    """Global seed: torch, numpy, python and the env's episode schedule (rank r of a torchrun job: seed + r)."""
    init_from: str | None = None
    """Checkpoint file or run folder of the previous stage (null: from scratch / none)."""
    resume: bool = False
    """Continue this run folder's latest readable checkpoint (stage=eval: its episodes.jsonl)."""
    num_threads: int | None = None
    """torch intra-op threads; null = torch's default."""
    keep_checkpoints: int = 2
    """``ckpt_<iteration>.pt`` files kept beside ``best.pt`` (the newest; >= 1, so resume can fall back)."""
    device: str = "auto"
    """Learner device: ``auto`` (CUDA when available) | ``cpu`` | ``cuda`` | ``cuda:N``; envs stay on the CPU."""
    logger: list[str] = field(default_factory=list)
    """Trackers beside ``metrics.jsonl``: any subset of csv, tensorboard, wandb, mlflow."""
