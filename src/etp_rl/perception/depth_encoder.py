"""Frozen depth view encoder: pooled depth layout + depth histogram (no training).

``[V,1,H,W]`` metres -> ``[V, grid² + bins]``: the depth average-pooled on a ``grid x grid`` layout (divided by
``max_depth_m``) and the fraction of pixels in ``bins`` equal-width depth bins over [0, max_depth_m],
computed on a ``hist_res²`` average-pooled copy of the view.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["PooledDepthEncoder"]


class PooledDepthEncoder(nn.Module):
    """Pooled depth bins. ``out_dim = grid² + bins`` (default 16 + 16 = 32)."""

    def __init__(self, grid: int = 4, bins: int = 16, max_depth_m: float = 10.0, hist_res: int = 16) -> None:
        super().__init__()
        self.hist_res = hist_res
        self.grid, self.bins, self.max_depth_m = grid, bins, max_depth_m
        self.out_dim = grid * grid + bins

    @torch.inference_mode()
    def forward(self, depth: torch.Tensor) -> torch.Tensor:
        """``depth`` [V,1,H,W] float metres -> [V, out_dim] float32 in [0, 1]."""
        d = (depth.float() / self.max_depth_m).clamp_(0.0, 1.0)
        if d.shape[-1] > self.hist_res:  # histogram of a pooled copy keeps the cost independent of H, W
            d = F.adaptive_avg_pool2d(d, self.hist_res)
        layout = F.adaptive_avg_pool2d(d, self.grid).flatten(1)
        idx = (d.flatten(1) * (self.bins - 1e-4)).long()  # [V,H·W] bin of each pixel
        v, nb = idx.shape[0], self.bins
        off = torch.arange(v, device=idx.device)[:, None] * nb
        hist = torch.bincount((idx + off).flatten(), minlength=v * nb).view(v, nb) / idx.shape[1]
        return torch.cat([layout, hist], 1)
