"""``Packing``: packed rows <-> padded layout round trips (zeros on padding), per-head views, dense batches."""

from __future__ import annotations

import pytest
import torch

from etp_rl.models.layers import Packing


def test_round_trips_and_heads():
    g = torch.Generator().manual_seed(0)
    lengths = torch.tensor([5, 1, 3, 0, 4])
    mask = torch.arange(5)[None] < lengths[:, None]
    pk = Packing(mask)
    x = torch.randn(5, 5, 8, generator=g)
    xp = pk.pack(x)
    assert torch.equal(xp, x[mask])  # real rows in row-major order
    out = pk.unpack(xp)
    assert torch.equal(out[mask], x[mask]) and (out[~mask] == 0).all()
    heads = pk.heads(xp, 2)  # [B,2,L,4]
    assert torch.equal(heads, out.view(5, 5, 2, 4).transpose(1, 2))
    assert torch.equal(pk.from_heads(heads), xp)


def test_dense_batch_is_a_reshape():
    pk = Packing(torch.ones(3, 4, dtype=torch.bool))
    x = torch.randn(3, 4, 6)
    assert pk.pack(x).data_ptr() == x.data_ptr() and torch.equal(pk.unpack(pk.pack(x)), x)


if __name__ == "__main__":
    pytest.main([__file__])
