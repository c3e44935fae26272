"""The root keys of the config (``conf/config.yaml``): what every stage reads besides its own group."""

from __future__ import annotations

from dataclasses import dataclass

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
