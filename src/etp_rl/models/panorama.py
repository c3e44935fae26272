"""Panorama encoder: the 12 view tokens of each visited node -> contextual view tokens (docs/reference.md §5.2).

Per view token: LN(W_rgb rgb) + LN(W_dep depth) + LN(W_ang angle) + NavType(candidate flag) + TokenType(1)
(the type table is shared with the text embeddings, as in the reference), then LN + dropout, then
``num_pano_layers`` pre-LN Transformer layers with a final LN.
"""

from __future__ import annotations

import torch
from torch import nn

from etp_rl.models.config import PlannerConfig
from etp_rl.models.layers import PreLNLayer

__all__ = ["PanoramaEncoder"]


class PanoramaEncoder(nn.Module):
    """``forward(rgb [R,12,Fr], depth [R,12,Fd], angles [12,4], cand [R,12] bool, type_row [H]) -> [R,12,H]``.

    ``R`` is the number of *real* visited panoramas (the planner packs them, so padding slots cost nothing).
    """

    def __init__(self, cfg: PlannerConfig):
        super().__init__()
        H, eps = cfg.hidden_size, cfg.layer_norm_eps
        self.rgb_linear = nn.Linear(cfg.rgb_dim, H)
        self.rgb_norm = nn.LayerNorm(H, eps=eps)
        self.depth_linear = nn.Linear(cfg.depth_dim, H)
        self.depth_norm = nn.LayerNorm(H, eps=eps)
        self.angle_linear = nn.Linear(cfg.angle_dim, H)
        self.angle_norm = nn.LayerNorm(H, eps=eps)
        self.nav_type_embeddings = nn.Embedding(2, H)  # 1 = candidate view, 0 = other
        self.norm = nn.LayerNorm(H, eps=eps)
        self.dropout = nn.Dropout(cfg.dropout)
        args = (H, cfg.num_heads, cfg.ffn_size, cfg.dropout, cfg.attn_dropout, eps)
        self.layers = nn.ModuleList(PreLNLayer(*args) for _ in range(cfg.num_pano_layers))
        self.final_norm = nn.LayerNorm(H, eps=cfg.pano_layer_norm_eps)

    def forward(self, rgb: torch.Tensor, depth: torch.Tensor, angles: torch.Tensor, cand: torch.Tensor,
                type_row: torch.Tensor) -> torch.Tensor:
        x = (
            self.rgb_norm(self.rgb_linear(rgb))
            + self.depth_norm(self.depth_linear(depth))
            + self.angle_norm(self.angle_linear(angles))[None]
            + self.nav_type_embeddings(cand.long())
            + type_row
        )
        x = self.dropout(self.norm(x))
        for layer in self.layers:
            x = layer(x, None)  # all 12 views are real: no mask
        return self.final_norm(x)
