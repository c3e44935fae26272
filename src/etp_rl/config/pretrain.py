"""Stage 1: offline joint pretraining (SAP + MLM), docs/reference.md §6."""

from __future__ import annotations

from dataclasses import dataclass, field

from .optim import OptimConfig

__all__ = ["PretrainConfig", "PretrainSource"]


@dataclass
class PretrainSource:
    name: str = "r2r"
    """Source name; without ``path`` it is the world's episode family (``env.dataset``: r2r | rxr)."""
    task_id: int = 1
    """1 R2R-style, 2 RxR-style, 3 augmented / LLM-annotated (written onto every sample of the source)."""
    weight: float = 1.0
    """Sampling weight of this source (batches mix sources in these proportions)."""
    path: str | None = None
    """An R2R-CE-format episode file in the same world (speaker / annotation outputs); null = the world's own."""
    max_episodes: int = -1
    """Episodes of this source rendered into the offline set (-1: ``pretrain.num_collect_episodes``)."""


@dataclass
class PretrainConfig:
    num_steps: int = 200
    """Optimiser steps (reference 500,000 at batch 128 on 4 GPUs; the default is a short CPU job)."""
    batch_size: int = 32
    """Samples per step (reference 32 per GPU)."""
    sap_weight: float = 1.0
    """SAP : MLM task ratio 1:1 (reference)."""
    mlm_weight: float = 1.0
    mask_prob: float = 0.15
    """MLM masking rate, 80/10/10 rule."""
    stop_prob: float = 0.15
    """Probability that a SAP sample is the full trajectory (target STOP), reference 0.15."""
    sources: list[PretrainSource] = field(default_factory=lambda: [PretrainSource()])
    val_split: str = "val_seen"
    """Checkpoint selection split (sum of SAP and MLM accuracy). NOT the reported split (reference used val_unseen)."""
    report_split: str | None = "val_unseen"
    """Split whose SAP / MLM accuracy of the best checkpoint is written to ``pretrain_summary.json`` (null: none)."""
    report_samples: int = 100
    """Episodes of ``report_split`` scored at the end (-1: all)."""
    val_every: int = 100
    val_samples: int = 40
    """Episodes of ``val_split`` whose expert steps are scored."""
    optim: OptimConfig = field(
        default_factory=lambda: OptimConfig(lr=5e-4, warmup_steps=20, decay="linear", max_grad_norm=5.0)
    )
    """Reference: lr 5e-5, warm-up 20k of 500k steps, linear decay, clip 5.0 (our tiny model, short budget: 5e-4)."""
    num_collect_episodes: int = 200
    """Expert trajectories rendered once into the offline dataset (-1: the whole training split)."""
