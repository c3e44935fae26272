"""AdamW with grouped weight decay and the reference's warm-up + decay schedules (docs/reference.md §6–8)."""

from __future__ import annotations

import math
from typing import Literal

import torch
from torch import nn

__all__ = ["make_optimizer", "make_scheduler", "lr_multiplier"]


def make_optimizer(
    model: nn.Module, *, lr: float, weight_decay: float = 0.01, betas: tuple[float, float] = (0.9, 0.98),
    fused: bool = False,
) -> torch.optim.AdamW:
    """AdamW over the trainable parameters; no weight decay on biases and LayerNorm weights (reference).

    ``fused``: torch's fused AdamW kernel (one pass per tensor, CPU and CUDA) instead of the default per-tensor
    loop; same update up to float rounding (base pretraining step on CPU 4.50 -> 4.10 s, benchmarks/README.md)."""
    decay, no_decay = [], []
    for name, p in model.named_parameters():
        if not p.requires_grad:
            continue
        (no_decay if p.ndim < 2 or "norm" in name.lower() or name.endswith(".bias") else decay).append(p)
    if not decay and not no_decay:
        raise ValueError("the model has no trainable parameters (check the `trainable` setting)")
    groups = [{"params": decay, "weight_decay": weight_decay}, {"params": no_decay, "weight_decay": 0.0}]
    return torch.optim.AdamW([g for g in groups if g["params"]], lr=lr, betas=tuple(betas),
                             fused=True if fused else None)


def lr_multiplier(
    step: int,
    *,
    warmup_steps: int,
    total_steps: int,
    decay: Literal["linear", "cosine", "constant"] = "linear",
    min_lr_ratio: float = 0.0,
) -> float:
    """Linear warm-up over ``warmup_steps``, then decay to ``min_lr_ratio`` at ``total_steps``."""
    if step < warmup_steps:
        return (step + 1) / max(1, warmup_steps)
    if decay == "constant" or total_steps <= warmup_steps:
        return 1.0
    frac = min(1.0, (step - warmup_steps) / max(1, total_steps - warmup_steps))
    if decay == "linear":
        shape = 1.0 - frac
    elif decay == "cosine":
        shape = 0.5 * (1.0 + math.cos(math.pi * frac))
    else:
        raise ValueError(f"unknown decay {decay!r}; expected 'linear', 'cosine' or 'constant'")
    return min_lr_ratio + (1.0 - min_lr_ratio) * shape


def make_scheduler(optimizer: torch.optim.Optimizer, **kwargs) -> torch.optim.lr_scheduler.LambdaLR:
    """``LambdaLR`` over ``lr_multiplier(step, **kwargs)``."""
    return torch.optim.lr_scheduler.LambdaLR(optimizer, lambda s: lr_multiplier(s, **kwargs))
