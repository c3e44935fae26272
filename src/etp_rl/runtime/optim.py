"""AdamW with grouped weight decay and the reference's warm-up + decay schedules (docs/reference.md §6–8)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Literal

import torch
from torch import nn

__all__ = ["make_optimizer", "make_scheduler", "lr_multiplier"]


def make_optimizer(
    model: nn.Module, *, lr: float, weight_decay: float = 0.01, betas: tuple[float, float] = (0.9, 0.98),
    fused: bool = False, lr_scale: Mapping[str, float] | None = None,
) -> torch.optim.AdamW:
    """AdamW over the trainable parameters; no weight decay on biases and LayerNorm weights (reference).

    ``fused``: torch's fused AdamW kernel (one pass per tensor, CPU and CUDA) instead of the default per-tensor
    loop; same update up to float rounding (base pretraining step on CPU 4.50 -> 4.10 s, benchmarks/README.md).
    ``lr_scale``: parameter-name prefix -> learning-rate multiplier, the longest matching prefix winning (e.g.
    ``{"text_encoder": 0.05, "text_encoder.proj": 1.0}``: a pretrained encoder fine-tuned slower than its new
    parts); unmatched parameters keep ``lr``. Empty: the two groups (decay, no decay) of the reference."""
    scales = dict(lr_scale or {})
    for prefix, v in scales.items():
        if not v > 0:
            raise ValueError(f"optim.lr_scale[{prefix!r}]={v} must be > 0")
    def under(name: str, prefix: str) -> bool:
        return name == prefix or name.startswith(prefix + ".")

    names = [n for n, _ in model.named_parameters()]
    unused = [k for k in scales if not any(under(n, k) for n in names)]
    if unused:
        raise ValueError(f"optim.lr_scale prefixes {unused} match no parameter of the model")

    def scale_of(name: str) -> float:
        hits = [k for k in scales if under(name, k)]
        return scales[max(hits, key=len)] if hits else 1.0

    groups: dict[tuple[float, bool], list[nn.Parameter]] = {}
    for name, p in model.named_parameters():
        if not p.requires_grad:
            continue
        no_decay = p.ndim < 2 or "norm" in name.lower() or name.endswith(".bias")
        groups.setdefault((scale_of(name), no_decay), []).append(p)
    if not groups:
        raise ValueError("the model has no trainable parameters (check the `trainable` setting)")
    order = sorted(groups, key=lambda k: (k[0] != 1.0, -k[0], k[1]))  # scale 1 first: decay, then no decay
    return torch.optim.AdamW([{"params": groups[k], "lr": lr * k[0], "weight_decay": 0.0 if k[1] else weight_decay}
                              for k in order], lr=lr, betas=tuple(betas), fused=True if fused else None)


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
