"""Optimiser and schedule settings shared by the stages."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["OptimConfig"]


@dataclass
class OptimConfig:
    lr: float = 5e-5
    """Peak learning rate."""
    weight_decay: float = 0.01
    """AdamW weight decay (none on biases / LayerNorm), reference 0.01."""
    betas: list[float] = field(default_factory=lambda: [0.9, 0.98])
    """AdamW betas, reference (0.9, 0.98)."""
    warmup_steps: int = 0
    """Linear warm-up steps."""
    decay: str = "linear"
    """After warm-up: linear | cosine | constant."""
    min_lr_ratio: float = 0.0
    """Final lr / peak lr."""
    max_grad_norm: float | None = None
    """Gradient-norm clip; null = no clipping."""
    lr_scale: dict[str, float] = field(default_factory=dict)
    """Parameter-name prefix -> lr multiplier, the longest prefix winning, e.g. ``{text_encoder: 0.05,
    text_encoder.proj: 1.0}`` to fine-tune a pretrained text encoder slower than the new parts (on the command
    line ``+pretrain.optim.lr_scale={text_encoder:0.05,text_encoder.proj:1.0}``). Empty: one lr."""
    fused: bool = False
    """torch's fused AdamW kernel: the same update up to float rounding, faster on CPU (base pretraining step
    4.50 -> 4.10 s). Off by default so that recorded runs reproduce bit for bit."""
