"""``etp_rl._numba_fma``: the kernels' fma and norm round exactly as torch's CPU kernels do."""

from __future__ import annotations

import numba
import numpy as np
import torch

from etp_rl._numba_fma import fma32, fma64, norm32


@numba.njit
def _norms(x):
    out = np.empty(len(x), np.float32)
    for t in range(len(x)):
        out[t] = norm32(x[t, 0], x[t, 1], x[t, 2])
    return out


@numba.njit
def _fmas(a, b, c, a64, b64, c64):
    o32, o64 = np.empty(len(a), np.float32), np.empty(len(a), np.float64)
    for t in range(len(a)):
        o32[t] = fma32(a[t], b[t], c[t])
        o64[t] = fma64(a64[t], b64[t], c64[t])
    return o32, o64


def test_norm32_is_torch_vector_norm_and_cdist() -> None:
    g = torch.Generator().manual_seed(0)
    x = torch.randn(100_000, 3, generator=g) * torch.logspace(-3, 2, 100_000)[:, None]
    assert np.array_equal(_norms(x.numpy()), x.norm(dim=-1).numpy())
    # 2-vectors (z = 0): torch.cdist without the matmul trick, as the nearest-viewpoint search uses it
    a, b = torch.randn(300, 2, generator=g) * 20, torch.randn(200, 2, generator=g) * 20
    d = torch.cdist(a, b, compute_mode="donot_use_mm_for_euclid_dist")
    diff = (a[:, None] - b[None]).reshape(-1, 2)
    got = _norms(torch.cat([diff, torch.zeros(len(diff), 1)], 1).numpy())
    assert np.array_equal(got, d.reshape(-1).numpy())
    # a plain sum of squares would not do: it differs in the last bit for a few percent of the vectors
    y = x.numpy()
    plain = np.sqrt(y[:, 0] * y[:, 0] + y[:, 1] * y[:, 1] + y[:, 2] * y[:, 2])
    assert (plain != x.norm(dim=-1).numpy()).mean() > 0.01


def test_fma_rounds_once() -> None:
    rng = np.random.default_rng(0)
    a, b, c = (rng.normal(size=50_000) for _ in range(3))
    o32, o64 = _fmas(a.astype(np.float32), b.astype(np.float32), c.astype(np.float32), a, b, c)
    # float32: the exact product fits float64, so one float64 add then one rounding is the exact fma (up to
    # double rounding, which these random inputs do not hit)
    want32 = (a.astype(np.float32).astype(np.float64) * b.astype(np.float32) + c.astype(np.float32)).astype(np.float32)
    assert np.array_equal(o32, want32)
    # float64: compare with exact rational arithmetic on a sample
    from fractions import Fraction

    for t in range(0, 50_000, 997):
        exact = Fraction(a[t]) * Fraction(b[t]) + Fraction(c[t])
        assert o64[t] == float(exact)
