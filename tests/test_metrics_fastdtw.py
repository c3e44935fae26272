"""``etp_rl._fastdtw.fastdtw_cost`` (what ``metrics`` uses) against the ``fastdtw`` 0.3.4 package itself."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from fastdtw import fastdtw

from etp_rl import metrics as M
from etp_rl._fastdtw import fastdtw_cost


def _cases(n_cases: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    out = []
    for t in range(n_cases):
        n, m = (int(v) for v in rng.integers(1, 60, size=2))
        kind = t % 4
        if kind == 0:  # unstructured
            x, y = rng.normal(size=(n, 3)), rng.normal(size=(m, 3))
        elif kind == 1:  # walks at 0.25 m, like the sampled paths
            x, y = np.cumsum(rng.normal(size=(n, 3)) * 0.25, 0), np.cumsum(rng.normal(size=(m, 3)) * 0.25, 0)
        elif kind == 2:  # a coarse lattice: many exact ties in the DP
            x, y = np.round(rng.normal(size=(n, 3)) * 2) / 4, np.round(rng.normal(size=(m, 3)) * 2) / 4
        else:  # collinear, evenly spaced
            x, y = np.zeros((n, 3)), np.zeros((m, 3))
            x[:, 0], y[:, 0] = np.arange(n) * 0.25, np.arange(m) * 0.25
        out.append((x, y))
    return out


@pytest.mark.parametrize("radius", [1, 2])
def test_cost_equals_the_package(radius: int) -> None:
    for x, y in _cases(120, seed=radius):
        ref = fastdtw(x, y, radius=radius, dist=2)[0]
        assert fastdtw_cost(x, y, radius) == pytest.approx(ref, rel=1e-12, abs=1e-12)


def test_degenerate_inputs() -> None:
    one = np.zeros((1, 3))
    many = np.arange(30, dtype=float).reshape(10, 3)
    assert fastdtw_cost(one, one) == 0.0
    assert fastdtw_cost(one, many) == pytest.approx(fastdtw(one, many, radius=1, dist=2)[0])
    assert fastdtw_cost(many, many) == 0.0
    with pytest.raises(ValueError, match="empty"):
        fastdtw_cost(np.zeros((0, 3)), many)
    with pytest.raises(ValueError, match=r"\[n,D\]"):
        fastdtw_cost(np.zeros((4, 3)), np.zeros((4, 2)))


def test_metrics_ndtw_unchanged() -> None:
    """metrics.ndtw (fastdtw mode) equals exp(-package cost / (|R| 3 m)) on padded batches."""
    cases = _cases(16, seed=7)
    T, R = max(len(x) for x, _ in cases), max(len(y) for _, y in cases)
    q, r = torch.zeros(len(cases), T, 3, dtype=torch.float64), torch.zeros(len(cases), R, 3, dtype=torch.float64)
    lq, lr = torch.zeros(len(cases), dtype=torch.long), torch.zeros(len(cases), dtype=torch.long)
    for b, (x, y) in enumerate(cases):
        q[b, : len(x)], r[b, : len(y)] = torch.from_numpy(x), torch.from_numpy(y)
        lq[b], lr[b] = len(x), len(y)
    got = M.ndtw(q, lq, r, lr, dedup=False)
    want = [np.exp(-fastdtw(x, y, radius=1, dist=2)[0] / (len(y) * 3.0)) for x, y in cases]
    assert torch.allclose(got, torch.tensor(want, dtype=torch.float64), rtol=1e-12, atol=0)


if __name__ == "__main__":
    pytest.main([__file__])
