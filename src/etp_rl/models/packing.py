"""``Packing``: where the real rows of a padded ``[B,L,...]`` batch live, and its length buckets for attention.

Row-wise layers (linear, LN, FFN, dropout) run on the *packed* real rows ``[T,...]``; only the SDPA core needs a
padded ``[B,heads,L,d]`` layout. For a self-attention over rows of very different lengths (instructions of 80-150
tokens padded to 150), padding to the batch's longest costs up to ~1.6x the exact attention work; ``buckets``
split the samples by length into a few groups, each padded only to its own longest (``LengthBucket``).
"""

from __future__ import annotations

import torch

__all__ = ["LengthBucket", "Packing"]

MIN_WIDTH = 128
"""Bucket only streams at least this wide (``width``). Measured (1 thread, B=32, 80-150 tokens, interleaved in one
process): base (384) fwd 1.05x, fwd+bwd 1.12-1.17x faster with buckets; tiny (64) fwd 1.02-1.04x but fwd+bwd
0.92-0.97x (the extra gathers and their backward cost more than the attention they save)."""
MIN_BUCKET = 8
"""Fewest samples per length bucket (smaller buckets cost more in per-call overhead than they save)."""
MAX_BUCKETS = 4
"""Most length buckets per batch."""
MIN_SAVING = 0.15
"""Bucket only when it removes at least this fraction of the padded attention work (sum of b * L^2)."""


class LengthBucket:
    """A group of samples padded to their own longest length ``L`` (a sub-layout of a ``Packing``).

    ``rows`` [T_k] = the bucket's rows in the packed tensor, ``slots`` [T_k] = their flat positions in the
    bucket's padded ``[b*L]`` layout, ``samples`` [b] = the bucket's samples in the batch (for slicing masks).
    """

    def __init__(self, samples: torch.Tensor, rows: torch.Tensor, slots: torch.Tensor, length: int):
        self.samples, self.rows, self.slots = samples, rows, slots
        self.b, self.L = samples.numel(), length

    def heads(self, xp: torch.Tensor, num_heads: int) -> torch.Tensor:
        """Packed rows [T,H] of the whole batch -> this bucket's padded per-head [b,heads,L,H/heads]."""
        H = xp.shape[-1]
        pad = xp.new_zeros(self.b * self.L, H).index_copy_(0, self.slots, xp.index_select(0, self.rows))
        return pad.view(self.b, self.L, num_heads, H // num_heads).transpose(1, 2)

    def from_heads(self, o: torch.Tensor) -> torch.Tensor:
        """SDPA output [b,heads,L,d] -> this bucket's rows [T_k, heads*d] (in ``rows`` order)."""
        b, h, L, d = o.shape
        return o.transpose(1, 2).reshape(b * L, h * d).index_select(0, self.slots)

    def mask(self, mask: torch.Tensor) -> torch.Tensor:
        """Batch mask [B,h|1,Lq|1,Lk] -> this bucket's [b,h|1,L|1,L]."""
        return mask.index_select(0, self.samples)[:, :, : self.L, : self.L]


class Packing:
    """Where the real rows of a padded ``[B,L,...]`` batch live: ``idx`` [T] = their flat positions in ``B*L``.

    Packed tensors are ``[T,...]`` (real rows only, in row-major order). Linear layers, LN, FFN and dropout are
    row-wise, so running them on the packed rows gives the real rows of the padded computation; only the SDPA
    core needs the padded ``[B,heads,L,d]`` layout (``heads``). Built once per batch and stream, shared by all
    layers. ``mask`` [B,L] bool (True = real row). With ``width`` (the stream's hidden size) >= ``MIN_WIDTH``,
    ``buckets`` group the samples by length for self-attention (empty when not worth it).
    """

    def __init__(self, mask: torch.Tensor, width: int | None = None):
        self.B, self.L = mask.shape
        self.mask = mask
        self.dense = bool(mask.all())  # no padding at all: pack/unpack are reshapes
        self.idx = mask.reshape(-1).nonzero().squeeze(1)
        bucketed = width is not None and width >= MIN_WIDTH and not self.dense
        self.buckets: tuple[LengthBucket, ...] = self._length_buckets() if bucketed else ()
        if self.buckets:  # packed row order of the concatenated bucket outputs -> batch row order
            self._merge = torch.argsort(torch.cat([bk.rows for bk in self.buckets]))

    def _length_buckets(self) -> tuple[LengthBucket, ...]:
        """Split the samples, sorted by padded length (last real position + 1), into equal-count groups."""
        pos = torch.arange(1, self.L + 1, device=self.mask.device)
        lengths = (pos * self.mask).amax(1)  # [B] padded length each sample needs
        num = min(MAX_BUCKETS, self.B // MIN_BUCKET)
        if num < 2:
            return ()
        order = torch.argsort(lengths, stable=True)
        groups = order.chunk(num)
        longest = [max(int(lengths[g].max()), 1) for g in groups]
        work = sum(g.numel() * L * L for g, L in zip(groups, longest))
        if work > (1 - MIN_SAVING) * self.B * self.L * self.L:
            return ()
        row_sample, row_pos = self.idx // self.L, self.idx % self.L
        rank = torch.empty_like(order)  # sample -> its index inside its bucket
        out = []
        for g, L in zip(groups, longest):
            rank[g] = torch.arange(g.numel(), device=g.device)
            rows = torch.isin(row_sample, g).nonzero().squeeze(1)
            slots = rank[row_sample[rows]] * L + row_pos[rows]
            out.append(LengthBucket(g, rows, slots, L))
        return tuple(out)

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

    def merge(self, parts: list[torch.Tensor]) -> torch.Tensor:
        """Per-bucket rows (``LengthBucket.from_heads``, in ``buckets`` order) -> packed [T,*] in batch order."""
        return torch.cat(parts).index_select(0, self._merge)
