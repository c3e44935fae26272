"""Text-guided graph refinement, the SAP head and the tied MLM head (docs/reference.md §5.5)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from etp_rl.models.config import PlannerConfig
from etp_rl.models.layers import MultiHeadAttention, Packing

__all__ = ["MLMHead", "SAPHead", "TextGuidedRefinement"]


class TextGuidedRefinement(nn.Module):
    """G = MHA(q=graph, kv=text) (no output projection, no residual); G' = LN(G + Drop(FC2(Drop(GELU(FC1 G))))).

    ``forward(graph [B,N,H], text [B,L,H], text_mask_add [B,1,1,L]) -> [B,N,H]``.
    """

    def __init__(self, cfg: PlannerConfig):
        super().__init__()
        H = cfg.hidden_size
        self.graph_query_text = MultiHeadAttention(H, cfg.num_heads, cfg.attn_dropout)
        self.fc1 = nn.Linear(H, H)
        self.fc2 = nn.Linear(H, H)
        self.dropout = nn.Dropout(cfg.dropout)
        self.norm = nn.LayerNorm(H, eps=cfg.layer_norm_eps)

    def forward(self, graph: torch.Tensor, text: torch.Tensor, text_mask: torch.Tensor) -> torch.Tensor:
        return self._ffn(self.graph_query_text(graph, text, text_mask))

    def forward_packed(self, gp: torch.Tensor, g_pk: Packing, tp: torch.Tensor, t_pk: Packing,
                       text_mask: torch.Tensor) -> torch.Tensor:
        """``forward`` on packed rows: graph ``gp`` [G,H], text ``tp`` [T,H] -> [G,H]."""
        return self._ffn(self.graph_query_text.forward_packed(gp, g_pk, tp, t_pk, text_mask))

    def _ffn(self, g: torch.Tensor) -> torch.Tensor:
        return self.norm(g + self.dropout(self.fc2(self.dropout(F.gelu(self.fc1(g))))))


class SAPHead(nn.Module):
    """Linear(2H->2H) -> ReLU -> LN -> Dropout -> Linear(2H->1) on [node ; refined]. ``[B,N,2H] -> [B,N]``."""

    def __init__(self, cfg: PlannerConfig):
        super().__init__()
        H2 = 2 * cfg.hidden_size
        self.net = nn.Sequential(
            nn.Linear(H2, H2), nn.ReLU(), nn.LayerNorm(H2, eps=cfg.layer_norm_eps), nn.Dropout(cfg.dropout),
            nn.Linear(H2, 1),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).squeeze(-1)


class MLMHead(nn.Module):
    """BERT LM head: Dense -> GELU -> LN -> decoder tied to the word embeddings (+ own bias). ``[.., H] -> [.., V]``."""

    def __init__(self, cfg: PlannerConfig, word_embeddings: nn.Embedding):
        super().__init__()
        H, Ht = cfg.hidden_size, cfg.text_width  # from the planner's width to the word embeddings'
        self.dense = nn.Linear(H, Ht)
        self.norm = nn.LayerNorm(Ht, eps=cfg.layer_norm_eps)
        self.bias = nn.Parameter(torch.zeros(cfg.vocab_size))
        self._word = [word_embeddings]  # a list: tied weight, not a second registered submodule

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.norm(F.gelu(self.dense(x)))
        return F.linear(h, self._word[0].weight, self.bias)
