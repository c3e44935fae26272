"""``Packing``: where the real rows of a padded ``[B,L,...]`` batch live (packed rows <-> padded layout).

Row-wise layers (linear, LN, FFN, dropout) run on the *packed* real rows ``[T,...]``; only the SDPA core needs a
padded ``[B,heads,L,d]`` layout. Length buckets for the SDPA (one call per group of similar lengths, each padded
to its own longest) were measured and dropped: with page faults out of the way (``keep_freed_cpu_memory``), base
B=32 forward 1.5-2 % faster, forward+backward 3-5 % slower (the per-bucket gathers and their backward cost more
than the padded attention they save); see benchmarks/README.md §7f.
"""

from __future__ import annotations

import torch

__all__ = ["Packing"]


class Packing:
    """Where the real rows of a padded ``[B,L,...]`` batch live: ``idx`` [T] = their flat positions in ``B*L``.

    Packed tensors are ``[T,...]`` (real rows only, in row-major order). Linear layers, LN, FFN and dropout are
    row-wise, so running them on the packed rows gives the real rows of the padded computation; only the SDPA
    core needs the padded ``[B,heads,L,d]`` layout (``heads``). ``mask`` [B,L] bool (True = real row). Built once
    per batch and stream, shared by all layers.
    """

    def __init__(self, mask: torch.Tensor):
        self.B, self.L = mask.shape
        self.mask = mask
        self.dense = bool(mask.all())  # no padding at all: pack/unpack are reshapes
        self.idx = mask.reshape(-1).nonzero().squeeze(1)

    def pack(self, x: torch.Tensor) -> torch.Tensor:
        """[B,L,*] -> [T,*]."""
        flat = x.reshape(self.B * self.L, *x.shape[2:])
        return flat if self.dense else flat.index_select(0, self.idx)

    def unpack(self, xp: torch.Tensor) -> torch.Tensor:
        """[T,*] -> [B,L,*] with zeros on padding rows."""
        if not self.dense:  # in place into fresh zeros: the out-of-place index_copy would clone them first
            xp = xp.new_zeros(self.B * self.L, *xp.shape[1:]).index_copy_(0, self.idx, xp)
        return xp.view(self.B, self.L, *xp.shape[1:])

    def heads(self, xp: torch.Tensor, num_heads: int) -> torch.Tensor:
        """Packed projections [T,H] -> padded per-head [B,heads,L,H/heads] (zeros on padding)."""
        H = xp.shape[-1]
        return self.unpack(xp).view(self.B, self.L, num_heads, H // num_heads).transpose(1, 2)

    def from_heads(self, o: torch.Tensor) -> torch.Tensor:
        """SDPA output [B,heads,L,d] -> packed [T, heads*d]."""
        B, h, L, d = o.shape
        return self.pack(o.transpose(1, 2).reshape(B, L, h * d))
