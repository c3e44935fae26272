"""Graph input embedding and the DPFT cross-modal encoder (docs/reference.md §5.3-5.4).

DPFT layer (``GraphLXRTXLayer`` with the text stream updated too; unshared weights):
  V1 = LN(V + Drop(Dense(MHA(q=V, kv=T))))   T1 = LN(T + Drop(Dense(MHA(q=T, kv=V))))   (both from the inputs)
  V2 = FFN(SelfAttn(V1; graph mask + sprel))  T2 = FFN(SelfAttn(T1; text mask))
with sprel = Linear(1,1)(pair_dist), shared by heads and layers, added to the graph self-attention mask.
"""

from __future__ import annotations

import torch
from torch import nn

from etp_rl.models.config import PlannerConfig
from etp_rl.models.layers import BertAttentionBlock, FeedForward, Packing
from etp_rl.models.text_encoder import task_drop_keep

__all__ = ["DPFTEncoder", "DPFTLayer", "GraphEmbedding"]


class GraphEmbedding(nn.Module):
    """node = img_feat + StepEmb(step) + TaskEmb(task) + LN(Linear(pos_fts)); no LN/dropout after the sum.

    ``forward(img [B,N,H], step_ids [B,N], task_id [B], node_mask [B,N], pos_fts [B,N,7]) -> [B,N,H]``. STOP
    (index 0) has a zero image feature, as in the reference. Task id on every real token, 0 on padding; the
    whole task embedding of a sample is dropped with ``task_drop_prob`` in training.
    """

    def __init__(self, cfg: PlannerConfig):
        super().__init__()
        H = cfg.hidden_size
        self.step_embeddings = nn.Embedding(cfg.max_step, H)
        self.task_embeddings = nn.Embedding(cfg.num_task_embeddings, H, padding_idx=0)
        self.pos_linear = nn.Linear(7, H)
        self.pos_norm = nn.LayerNorm(H, eps=cfg.layer_norm_eps)
        self.task_drop_prob = cfg.task_drop_prob

    def forward(self, img: torch.Tensor, step_ids: torch.Tensor, task_id: torch.Tensor, node_mask: torch.Tensor,
                pos_fts: torch.Tensor) -> torch.Tensor:
        task = self.task_embeddings(task_id[:, None] * node_mask.long())
        keep = task_drop_keep(img.shape[0], self.task_drop_prob, self.training, img.device)
        if keep is not None:
            task = task * keep.to(task.dtype)
        step = self.step_embeddings(step_ids.clamp_max(self.step_embeddings.num_embeddings - 1))
        return img + step + task + self.pos_norm(self.pos_linear(pos_fts))


class DPFTLayer(nn.Module):
    """One symmetric cross-modal layer. ``forward(T [B,L,H], V [B,N,H], masks) -> (T2, V2)``."""

    def __init__(self, cfg: PlannerConfig):
        super().__init__()
        a = (cfg.hidden_size, cfg.num_heads, cfg.dropout, cfg.attn_dropout, cfg.layer_norm_eps)
        f = (cfg.hidden_size, cfg.ffn_size, cfg.dropout, cfg.layer_norm_eps)
        self.graph_cross = BertAttentionBlock(*a)  # graph <- text (``visual_attention``)
        self.text_cross = BertAttentionBlock(*a)  # text <- graph (``text_attention``)
        self.graph_self = BertAttentionBlock(*a)
        self.graph_ffn = FeedForward(*f)
        self.text_self = BertAttentionBlock(*a)
        self.text_ffn = FeedForward(*f)

    def forward(self, text: torch.Tensor, graph: torch.Tensor, text_mask: torch.Tensor, graph_mask: torch.Tensor,
                graph_self_mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        g1 = self.graph_cross(graph, text, text_mask)
        t1 = self.text_cross(text, graph, graph_mask)
        g2 = self.graph_ffn(self.graph_self(g1, g1, graph_self_mask))
        t2 = self.text_ffn(self.text_self(t1, t1, text_mask))
        return t2, g2

    def forward_packed(self, tp: torch.Tensor, t_pk: Packing, gp: torch.Tensor, g_pk: Packing,
                       text_mask: torch.Tensor, graph_mask: torch.Tensor, graph_self_mask: torch.Tensor
                       ) -> tuple[torch.Tensor, torch.Tensor]:
        """``forward`` on packed real rows: text ``tp`` [T,H], graph ``gp`` [G,H] -> (T2 [T,H], V2 [G,H]).

        Every projection, LN and FFN runs on real rows only; the four SDPA cores use the padded layouts.
        """
        g1 = self.graph_cross.forward_packed(gp, g_pk, tp, t_pk, text_mask)
        t1 = self.text_cross.forward_packed(tp, t_pk, gp, g_pk, graph_mask)
        g2 = self.graph_ffn(self.graph_self.forward_packed(g1, g_pk, g1, g_pk, graph_self_mask))
        t2 = self.text_ffn(self.text_self.forward_packed(t1, t_pk, t1, t_pk, text_mask))
        return t2, g2


class DPFTEncoder(nn.Module):
    """Graph embedding + ``num_dpft_layers`` DPFT layers (the reference's trainable ``global_encoder``).

    ``forward(text [B,L,H], text_mask_add [B,1,1,L], graph_in [B,N,H], node_mask [B,N], pair_dist [B,N,N])``
    returns (text [B,L,H], graph [B,N,H]). Masks are built here once and shared by all layers.
    """

    def __init__(self, cfg: PlannerConfig):
        super().__init__()
        self.embed = GraphEmbedding(cfg)
        self.sprel_linear = nn.Linear(1, 1)
        self.layers = nn.ModuleList(DPFTLayer(cfg) for _ in range(cfg.num_dpft_layers))

    def graph_masks(self, node_mask: torch.Tensor, pair_dist: torch.Tensor, dtype: torch.dtype
                    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(key mask [B,1,1,N], self-attention mask + sprel bias [B,1,N,N]), additive, built once per batch."""
        neg = torch.zeros(node_mask.shape, dtype=dtype, device=node_mask.device).masked_fill(~node_mask, -torch.inf)
        graph_mask = neg[:, None, None, :]  # [B,1,1,N]
        sprel = self.sprel_linear(pair_dist.to(dtype)[..., None]).squeeze(-1)  # [B,N,N]
        return graph_mask, (graph_mask + sprel[:, None]).to(dtype)  # shared across heads

    def forward(self, text: torch.Tensor, text_mask: torch.Tensor, graph: torch.Tensor, node_mask: torch.Tensor,
                pair_dist: torch.Tensor, text_real: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Padded interface. ``text_real`` [B,L] bool (default: keys not masked in ``text_mask``) selects the
        text rows that are computed; padding rows of both outputs are zeros."""
        if text_real is None:
            text_real = text_mask[:, 0, 0] == 0
        t_pk, g_pk = Packing(text_real), Packing(node_mask)
        tp, gp = self.forward_packed(t_pk.pack(text), t_pk, text_mask, g_pk.pack(graph), g_pk, pair_dist)
        return t_pk.unpack(tp), g_pk.unpack(gp)

    def forward_packed(self, tp: torch.Tensor, t_pk: Packing, text_mask: torch.Tensor, gp: torch.Tensor,
                       g_pk: Packing, pair_dist: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The DPFT layers on packed rows: text ``tp`` [T,H] (rows ``t_pk``), graph ``gp`` [G,H] (rows ``g_pk``,
        whose mask is the node mask), ``pair_dist`` [B,N,N] padded. Returns (text [T,H], graph [G,H])."""
        graph_mask, graph_self_mask = self.graph_masks(g_pk.mask, pair_dist, gp.dtype)
        for layer in self.layers:
            tp, gp = layer.forward_packed(tp, t_pk, gp, g_pk, text_mask, graph_mask, graph_self_mask)
        return tp, gp
