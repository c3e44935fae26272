"""Keep parameters' autograd version counters honest under torch's fused optimizers.

The planner's caches (the per-episode text cache, the bf16 weight copies) are invalidated by a parameter's
``_version``, which every in-place update bumps, except torch's fused optimizer kernels: ``AdamW(fused=True)``
updates the weights without bumping it (measured, torch 2.13; the for-loop and foreach paths do bump it). A
stale cache then keeps serving the old weights (a bf16_training run with a fused AdamW did not learn). Importing
``etp_rl.models`` registers one global optimizer step post-hook that bumps the counters of the parameters a
fused optimizer just stepped, which is what the kernel should have done.
"""

from __future__ import annotations

from typing import Any

import torch
from torch.autograd.graph import increment_version
from torch.optim.optimizer import register_optimizer_step_post_hook

__all__ = ["bump_fused_step_versions"]


def bump_fused_step_versions(optimizer: torch.optim.Optimizer, args: Any = (), kwargs: Any = None) -> None:
    """Step post-hook: after a fused optimizer's step, bump the version of every parameter it updated."""
    if optimizer.defaults.get("fused"):
        increment_version([p for g in optimizer.param_groups for p in g["params"] if p.grad is not None])


_HANDLE = register_optimizer_step_post_hook(bump_fused_step_versions)
