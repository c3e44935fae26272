"""``Packing`` length buckets: they partition the real rows, and bucketed self-attention == one padded SDPA."""

from __future__ import annotations

import pytest
import torch
from _models_common import obs, tiny_planner

from etp_rl.models import packing
from etp_rl.models.layers import MultiHeadAttention, Packing, additive_key_mask


def _mask(lengths: torch.Tensor, L: int | None = None) -> torch.Tensor:
    return torch.arange(L or int(lengths.max()))[None] < lengths[:, None]


def test_buckets_partition_rows_and_merge_restores_order():
    g = torch.Generator().manual_seed(0)
    lengths = torch.randint(5, 60, (32,), generator=g)
    pk = Packing(_mask(lengths), width=128)
    assert len(pk.buckets) == packing.MAX_BUCKETS
    rows = torch.cat([bk.rows for bk in pk.buckets])
    assert torch.equal(rows.sort().values, torch.arange(int(lengths.sum())))  # a partition of the packed rows
    for bk in pk.buckets:
        assert bk.L == int(lengths[bk.samples].max())  # each bucket padded to its own longest only
    xp = torch.randn(int(lengths.sum()), 8, generator=g)
    assert torch.equal(pk.merge([xp.index_select(0, bk.rows) for bk in pk.buckets]), xp)


def test_no_buckets_when_narrow_small_equal_or_dense():
    lengths = torch.randint(5, 60, (32,), generator=torch.Generator().manual_seed(1))
    assert Packing(_mask(lengths)).buckets == ()  # no width given
    assert Packing(_mask(lengths), width=64).buckets == ()  # below MIN_WIDTH
    assert Packing(_mask(lengths[:8]), width=128).buckets == ()  # too few samples for two buckets
    assert Packing(_mask(torch.full((32,), 40)), width=128).buckets == ()  # equal lengths: nothing saved
    assert Packing(torch.ones(32, 10, dtype=torch.bool), width=128).buckets == ()  # no padding


@pytest.mark.parametrize("bias", [False, True])
def test_bucketed_self_attention_equals_padded(bias):
    """Outputs and gradients of the bucketed path match one SDPA over the whole padded batch, also with a full
    [B,1,L,L] additive mask (as the graph self-attention's sprel bias)."""
    g = torch.Generator().manual_seed(2)
    B, H = 24, 128
    lengths = torch.randint(3, 50, (B,), generator=g)
    m = _mask(lengths)
    mask = additive_key_mask(m)
    if bias:
        mask = mask + torch.randn(B, 1, m.shape[1], m.shape[1], generator=g)
    torch.manual_seed(0)
    mha = MultiHeadAttention(H, 4, 0.0)
    plain, bucketed = Packing(m), Packing(m, width=H)
    assert bucketed.buckets
    xp = torch.randn(int(lengths.sum()), H, generator=g)
    outs, grads = [], []
    for pk in (plain, bucketed):
        x = xp.clone().requires_grad_()
        out = mha.forward_packed(x, pk, x, pk, mask)
        (out * torch.linspace(-1, 1, H)).sum().backward()
        outs.append(out.detach())
        grads.append(x.grad)
    torch.testing.assert_close(outs[1], outs[0], atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(grads[1], grads[0], atol=1e-6, rtol=1e-5)


def test_planner_logits_same_with_and_without_buckets(monkeypatch):
    """A 128-wide planner on 16 samples of 4-40 tokens: the text encoder and DPFT text stream use buckets; logits
    and gradients equal the bucket-free run."""
    p = tiny_planner(hidden_size=128, ffn_size=128, text_cache=False).eval()
    td = obs(16, seed=3, text_len=torch.randint(4, 41, (16,), generator=torch.Generator().manual_seed(4)))
    assert Packing(td["instruction", "attention_mask"].bool(), width=128).buckets  # the path under test is taken
    runs = []
    for num in (packing.MAX_BUCKETS, 1):
        monkeypatch.setattr(packing, "MAX_BUCKETS", num)
        p.zero_grad(set_to_none=True)
        logits = p(td)
        fin = torch.isfinite(logits)
        logits[fin].sum().backward()
        runs.append((logits.detach(), p.text_encoder.layers[0].attention.attn.query.weight.grad.clone()))
    torch.testing.assert_close(runs[0][0], runs[1][0], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(runs[0][1], runs[1][1], atol=1e-6, rtol=1e-4)


if __name__ == "__main__":
    pytest.main([__file__])
