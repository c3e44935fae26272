"""Stage 2: online DAgger SFT, docs/reference.md §7."""

from __future__ import annotations

from dataclasses import dataclass, field

from .optim import OptimConfig

SCORE_METRIC = "sr+spl"
"""The default select_metric, and the score logged as eval/score when select_metric="last" selects nothing."""

__all__ = ["SFTConfig"]


@dataclass
class SFTConfig:
    num_iters: int = 30
    """Iterations; each runs one rollout per env slot and one optimiser step (reference 30,000)."""
    num_envs: int = 8
    """Episodes per iteration (reference 8 envs x 4 GPUs = 32)."""
    teacher_initial: float = 0.75
    """p0 of the teacher ratio p = p0^(floor(it/interval)+1)."""
    teacher_decay_interval: int = 8
    """Reference 2000 (R2R) / 5000 (RxR) iterations."""
    teacher_floor: float = 0.15
    """p is cut to 0 once <= this (reference 0.15)."""
    teacher_min: float = 0.0
    """Lower bound on p after the cut (reference 0: the teacher stops acting once p <= teacher_floor)."""
    student_action: str = "sample"
    """sample (reference, T = 1) | argmax."""
    num_collectors: int = 1
    """Collector processes (``Collector(num_collectors=k)``); ``num_envs`` is split across them. Exact resume
    (same result as an uninterrupted run) holds for 1; with k > 1 a resumed run restarts the workers' streams."""
    collector: str = "local"
    """local (``Collector``: in process, or ``num_collectors`` worker processes) | ray (TorchRL's ``RayCollector``
    with ``num_collectors`` remote collectors; root ``ray.*`` settings, docs/scale.md)."""
    train_subset: str = "sft"
    """Part of the training episodes: sft (90 %) | rft (10 %) | all. The paper's 90/10 split."""
    eval_every: int = 10
    eval_split: str = "val_seen"
    """Checkpoint selection split (reference swept val_unseen: not copied)."""
    eval_episodes: int = 40
    select_metric: str = SCORE_METRIC
    """best.pt = the checkpoint with the highest score: metric names joined by "+" (sr+spl R2R-style, ndtw+sdtw
    RxR-style; terms sr, spl, ndtw, sdtw, osr), or "last" (no selection: best.pt is the newest checkpoint;
    eval/score is still SR + SPL)."""
    optim: OptimConfig = field(
        default_factory=lambda: OptimConfig(lr=2e-4, warmup_steps=5, decay="constant", min_lr_ratio=1.0)
    )
    """Reference R2R: lr 1e-5, warm-up 500, constant after warm-up, no clipping (tiny model here: 2e-4)."""
