"""``layers.sdpa`` / ``layers.math_attention``: the written-out attention equals torch's SDPA, and bf16 with
autograd on CPU takes it."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from etp_rl.models import layers
from etp_rl.models.layers import additive_key_mask, math_attention, sdpa


def _qkv(dtype=torch.float32, requires_grad=False):
    g = torch.Generator().manual_seed(0)
    q, k, v = (torch.randn(3, 2, n, 8, generator=g, dtype=torch.float32) for n in (5, 7, 7))
    keep = torch.ones(3, 7, dtype=torch.bool)
    keep[0, 4:] = False
    keep[2, 1:] = False  # one real key only
    out = [t.to(dtype).requires_grad_(requires_grad) for t in (q, k, v)]
    return (*out, additive_key_mask(keep, dtype))


def test_math_attention_equals_sdpa():
    q, k, v, mask = _qkv(requires_grad=True)
    ref = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
    out = math_attention(q, k, v, mask, 0.0)
    torch.testing.assert_close(out, ref, atol=1e-6, rtol=1e-6)
    gr = torch.autograd.grad(ref.square().sum(), (q, k, v))
    go = torch.autograd.grad(out.square().sum(), (q, k, v))
    for a, b in zip(go, gr):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)
    assert torch.allclose(out[2], v[2, :, :1].expand(-1, 5, -1))  # a single real key: its value, exactly


def test_math_attention_dropout_drops_weights():
    q, k, v, mask = _qkv()
    torch.manual_seed(0)
    out = math_attention(q, k, v, mask, 0.5)
    assert torch.isfinite(out).all() and not torch.allclose(out, math_attention(q, k, v, mask, 0.0))


def test_sdpa_dispatch(monkeypatch):
    """bf16 + grad on CPU -> math_attention (the flash bf16 backward is slow); fp32 or grad-free bf16 -> SDPA."""
    calls = []
    monkeypatch.setattr(layers, "math_attention", lambda *a: calls.append(a) or math_attention(*a))
    sdpa(*_qkv(torch.bfloat16, requires_grad=True), 0.0)
    assert len(calls) == 1
    with torch.no_grad():
        sdpa(*_qkv(torch.bfloat16, requires_grad=True), 0.0)
    sdpa(*_qkv(torch.float32, requires_grad=True), 0.0)
    assert len(calls) == 1
    q, k, v, mask = _qkv(torch.bfloat16, requires_grad=True)
    ref = F.scaled_dot_product_attention(*(t.detach().float() for t in (q, k, v)), attn_mask=mask.float())
    assert (sdpa(q, k, v, mask, 0.0).float() - ref).abs().max() < 0.03
