"""Transformer building blocks shared by the planner: SDPA attention, post-LN BERT layers, pre-LN layers.

All attention goes through ``torch.nn.functional.scaled_dot_product_attention``. Masks are *additive* float
tensors broadcastable to ``[B, heads, Lq, Lk]`` (0 = keep, -inf = drop), built once per batch by the caller
(``additive_key_mask``) and reused by every layer.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from etp_rl.models.packing import Packing

__all__ = [
    "BertAttentionBlock",
    "BertLayer",
    "FeedForward",
    "MultiHeadAttention",
    "Packing",
    "PreLNLayer",
    "additive_key_mask",
    "math_attention",
    "sdpa",
]


def additive_key_mask(key_mask: torch.Tensor, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """[B, Lk] bool (True = real) -> [B, 1, 1, Lk] additive mask (0 real, -inf padding)."""
    out = torch.zeros(key_mask.shape, dtype=dtype, device=key_mask.device)
    return out.masked_fill(~key_mask, float("-inf"))[:, None, None, :]


def sdpa(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, mask: torch.Tensor | None, dropout_p: float
         ) -> torch.Tensor:
    """``scaled_dot_product_attention`` [B,h,Lq,d] with the additive mask cast to the query dtype.

    bf16 with autograd on CPU (autocast or ``bf16_training``) runs ``math_attention`` instead: torch's CPU
    flash-attention *backward* in bf16 is 7-10x slower than in fp32 (measured, torch 2.13), while two bf16
    matmuls and a softmax run on AMX. Grad-free bf16 calls keep the flash kernel (fast forward).
    """
    if mask is not None and mask.dtype != q.dtype:
        mask = mask.to(q.dtype)  # autocast / bf16 weights: the mask follows the query dtype
    if q.dtype == torch.bfloat16 and q.device.type == "cpu" and torch.is_grad_enabled() and (
            q.requires_grad or k.requires_grad or v.requires_grad):
        return math_attention(q, k, v, mask, dropout_p)
    return F.scaled_dot_product_attention(q, k, v, attn_mask=mask, dropout_p=dropout_p)


def math_attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, mask: torch.Tensor | None, dropout_p: float
                   ) -> torch.Tensor:
    """``softmax(q k^T / sqrt(d) + mask) v`` written out ([B,h,Lq,d]), same semantics as SDPA (dropout on the
    attention weights). Every query row must see at least one unmasked key (else NaN), as the planner's are."""
    scores = torch.matmul(q * q.shape[-1] ** -0.5, k.transpose(-1, -2))
    if mask is not None:
        scores = scores + mask
    probs = scores.softmax(-1)
    if dropout_p > 0.0:
        probs = F.dropout(probs, dropout_p)
    return torch.matmul(probs, v)


class MultiHeadAttention(nn.Module):
    """Multi-head attention (q/k/v projections + SDPA), without output projection.

    Names follow BERT's ``BertSelfAttention`` (``query``/``key``/``value``) so pretrained weights map 1:1.
    ``forward(q_in [B,Lq,H], kv_in [B,Lk,H], mask [B,1|h,Lq|1,Lk]) -> [B,Lq,H]``.
    """

    def __init__(self, hidden_size: int, num_heads: int, attn_dropout: float, kv_size: int | None = None):
        super().__init__()
        if hidden_size % num_heads:
            raise ValueError(f"hidden_size {hidden_size} is not divisible by num_heads {num_heads}")
        kv_size = kv_size or hidden_size
        self.num_heads = num_heads
        self.query = nn.Linear(hidden_size, hidden_size)
        self.key = nn.Linear(kv_size, hidden_size)
        self.value = nn.Linear(kv_size, hidden_size)
        self.attn_dropout = attn_dropout

    def _split(self, x: torch.Tensor) -> torch.Tensor:
        B, L, H = x.shape
        return x.view(B, L, self.num_heads, H // self.num_heads).transpose(1, 2)

    def forward(self, q_in: torch.Tensor, kv_in: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        q, k, v = self._split(self.query(q_in)), self._split(self.key(kv_in)), self._split(self.value(kv_in))
        out = sdpa(q, k, v, mask, self.attn_dropout if self.training else 0.0)
        B, h, L, d = out.shape
        return out.transpose(1, 2).reshape(B, L, h * d)

    def forward_packed(self, qp: torch.Tensor, q_pk: Packing, kvp: torch.Tensor, kv_pk: Packing,
                       mask: torch.Tensor | None) -> torch.Tensor:
        """``forward`` on packed rows: ``qp`` [Tq,H] (rows ``q_pk``), ``kvp`` [Tk,Hkv] (rows ``kv_pk``) -> [Tq,H].

        Projections run on the real rows only; SDPA on the padded layout (padding keys must be masked).
        """
        h = self.num_heads
        q, k, v = q_pk.heads(self.query(qp), h), kv_pk.heads(self.key(kvp), h), kv_pk.heads(self.value(kvp), h)
        return q_pk.from_heads(sdpa(q, k, v, mask, self.attn_dropout if self.training else 0.0))


class FeedForward(nn.Module):
    """Post-LN BERT FFN: ``LN(x + Drop(W2 GELU(W1 x)))`` (``intermediate`` / ``output`` in BERT)."""

    def __init__(self, hidden_size: int, ffn_size: int, dropout: float, eps: float):
        super().__init__()
        self.intermediate = nn.Linear(hidden_size, ffn_size)
        self.output = nn.Linear(ffn_size, hidden_size)
        self.dropout = nn.Dropout(dropout)
        self.norm = nn.LayerNorm(hidden_size, eps=eps)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.norm(x + self.dropout(self.output(F.gelu(self.intermediate(x)))))


class BertAttentionBlock(nn.Module):
    """Post-LN attention block: ``LN(q + Drop(Dense(MHA(q, kv))))`` (BERT ``BertAttention``)."""

    def __init__(self, hidden_size: int, num_heads: int, dropout: float, attn_dropout: float, eps: float):
        super().__init__()
        self.attn = MultiHeadAttention(hidden_size, num_heads, attn_dropout)
        self.dense = nn.Linear(hidden_size, hidden_size)
        self.dropout = nn.Dropout(dropout)
        self.norm = nn.LayerNorm(hidden_size, eps=eps)

    def forward(self, q_in: torch.Tensor, kv_in: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        return self.norm(q_in + self.dropout(self.dense(self.attn(q_in, kv_in, mask))))

    def forward_packed(self, qp: torch.Tensor, q_pk: Packing, kvp: torch.Tensor, kv_pk: Packing,
                       mask: torch.Tensor | None) -> torch.Tensor:
        """``forward`` on packed rows (see ``MultiHeadAttention.forward_packed``). ``[Tq,H] -> [Tq,H]``."""
        return self.norm(qp + self.dropout(self.dense(self.attn.forward_packed(qp, q_pk, kvp, kv_pk, mask))))


class BertLayer(nn.Module):
    """One post-LN BERT encoder layer: self-attention block then FFN. ``[B,L,H] -> [B,L,H]``."""

    def __init__(self, hidden_size: int, num_heads: int, ffn_size: int, dropout: float, attn_dropout: float,
                 eps: float):
        super().__init__()
        self.attention = BertAttentionBlock(hidden_size, num_heads, dropout, attn_dropout, eps)
        self.ffn = FeedForward(hidden_size, ffn_size, dropout, eps)

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        return self.ffn(self.attention(x, x, mask))

    def forward_packed(self, xp: torch.Tensor, pk: Packing, mask: torch.Tensor) -> torch.Tensor:
        """Same layer on *packed* real tokens ``xp`` [T,H] (rows ``pk``).

        Projections, LN and FFN run on the T real tokens only; just the SDPA core sees the padded [B,L] layout.
        Real-token outputs equal ``forward`` on the padded batch.
        """
        return self.ffn(self.attention.forward_packed(xp, pk, xp, pk, mask))


class PreLNLayer(nn.Module):
    """Pre-LN Transformer encoder layer (the reference's panorama encoder, ``create_transformer_encoder``).

    ``x + Drop(Dense(MHA(LN x)))`` then ``x + Drop(W2 Drop(GELU(W1 LN x)))``. ``[B,L,H] -> [B,L,H]``.
    """

    def __init__(self, hidden_size: int, num_heads: int, ffn_size: int, dropout: float, attn_dropout: float,
                 eps: float):
        super().__init__()
        self.norm1 = nn.LayerNorm(hidden_size, eps=eps)
        self.attn = MultiHeadAttention(hidden_size, num_heads, attn_dropout)
        self.dense = nn.Linear(hidden_size, hidden_size)
        self.norm2 = nn.LayerNorm(hidden_size, eps=eps)
        self.linear1 = nn.Linear(hidden_size, ffn_size)
        self.linear2 = nn.Linear(ffn_size, hidden_size)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        h = self.norm1(x)
        x = x + self.dropout(self.dense(self.attn(h, h, mask)))
        h = self.norm2(x)
        return x + self.dropout(self.linear2(self.dropout(F.gelu(self.linear1(h)))))
