"""Stage-1 pretraining objectives: masked language modelling (MLM) and single-step action prediction (SAP).

Follows the reference (docs/reference.md §6): MLM masks 15 % of the real, non-special tokens with the BERT
80/10/10 rule (80 % -> [MASK], 10 % -> a random token, 10 % unchanged); SAP is cross-entropy of the planner's
masked action logits to the next ground-truth node (STOP at the end of the trajectory).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

__all__ = ["mask_tokens", "mlm_loss", "sap_loss"]

IGNORE_INDEX = -100


def mask_tokens(
    input_ids: torch.Tensor,
    attention_mask: torch.Tensor,
    *,
    mask_token_id: int,
    vocab_size: int,
    special_ids: tuple[int, ...] = (0, 101, 102),
    mask_prob: float = 0.15,
    generator: torch.Generator | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """BERT masking of ``input_ids`` [B,L].

    Returns ``(masked_ids [B,L], labels [B,L])`` with labels = the original id at masked positions and -100
    elsewhere. Every sequence with at least one maskable token gets at least one masked position.
    """
    g = generator
    maskable = attention_mask.bool() & ~torch.isin(input_ids, torch.tensor(special_ids, device=input_ids.device))
    u = torch.rand(input_ids.shape, generator=g, device=input_ids.device)
    chosen = (u < mask_prob) & maskable
    # guarantee one masked token per row that has any maskable token (short instructions)
    none = ~chosen.any(-1) & maskable.any(-1)
    if none.any():
        score = torch.where(maskable, u, torch.full_like(u, 2.0))
        first = score.argmin(-1)
        chosen[none, first[none]] = True
    labels = torch.where(chosen, input_ids, torch.full_like(input_ids, IGNORE_INDEX))
    r = torch.rand(input_ids.shape, generator=g, device=input_ids.device)
    to_mask = chosen & (r < 0.8)
    to_rand = chosen & (r >= 0.8) & (r < 0.9)
    rand_ids = torch.randint(999, vocab_size, input_ids.shape, generator=g, device=input_ids.device)
    masked = torch.where(to_mask, torch.full_like(input_ids, mask_token_id), input_ids)
    masked = torch.where(to_rand, rand_ids, masked)
    return masked, labels


def mlm_loss(logits: torch.Tensor, labels: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Cross-entropy over masked positions. ``logits`` [B,L,V] (or [K,V] already gathered), ``labels`` [B,L].

    Returns ``(loss, accuracy)``; accuracy is over masked positions.
    """
    if logits.dim() == 3:
        sel = labels != IGNORE_INDEX
        logits, labels = logits[sel], labels[sel]
    else:
        labels = labels[labels != IGNORE_INDEX]
    if labels.numel() == 0:
        zero = logits.sum() * 0
        return zero, zero.detach()
    loss = F.cross_entropy(logits.float(), labels)
    acc = (logits.argmax(-1) == labels).float().mean()
    return loss, acc.detach()


def sap_loss(logits: torch.Tensor, action_mask: torch.Tensor, target: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Cross-entropy of masked action ``logits`` [B,N] to ``target`` [B] (< 0 ignored). Returns (loss, accuracy)."""
    masked = logits.float().masked_fill(~action_mask, float("-inf"))
    valid = target >= 0
    if not valid.any():
        zero = logits.sum() * 0
        return zero, zero.detach()
    loss = F.cross_entropy(masked[valid], target[valid])
    acc = (masked[valid].argmax(-1) == target[valid]).float().mean()
    return loss, acc.detach()
