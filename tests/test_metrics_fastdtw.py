"""``etp_rl._fastdtw`` (the numba FastDTW that ``metrics`` uses) against the ``fastdtw`` 0.3.4 package itself, with ``==``."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from fastdtw import fastdtw

from etp_rl import _fastdtw
from etp_rl import metrics as M
from etp_rl._fastdtw import fastdtw_cost, fastdtw_cost_batch


def _series(kind: int, n: int, rng: np.random.Generator) -> np.ndarray:
    if kind == 0:  # unstructured
        return rng.normal(size=(n, 3))
    if kind == 1:  # walks at 0.25 m, like the sampled paths
        return np.cumsum(rng.normal(size=(n, 3)) * 0.25, 0)
    if kind == 2:  # a coarse lattice: many exact ties in the DP
        return np.round(rng.normal(size=(n, 3)) * 2) / 4
    x = np.zeros((n, 3))  # collinear, evenly spaced
    x[:, 0] = np.arange(n) * 0.25
    return x


def _cases(n_cases: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random pairs, lengths 1..60, the four kinds in turn; then every length 1..60 against 61 - length."""
    rng = np.random.default_rng(seed)
    out = []
    for t in range(n_cases):
        n, m = (int(v) for v in rng.integers(1, 61, size=2))
        out.append((_series(t % 4, n, rng), _series(t % 4, m, rng)))
    for n in range(1, 61):
        out.append((_series(n % 4, n, rng), _series(n % 4, 61 - n, rng)))
    return out


def _pad(cases: list[tuple[np.ndarray, np.ndarray]], seed: int = 0):
    """Padded [B,T,3] / [B,R,3] batches with lengths; padding is random junk (it must never be read)."""
    rng = np.random.default_rng(seed)
    T, R = max(len(x) for x, _ in cases), max(len(y) for _, y in cases)
    q, r = rng.normal(size=(len(cases), T, 3)) * 1e3, rng.normal(size=(len(cases), R, 3)) * 1e3
    lq, lr = np.array([len(x) for x, _ in cases]), np.array([len(y) for _, y in cases])
    for b, (x, y) in enumerate(cases):
        q[b, : len(x)], r[b, : len(y)] = x, y
    return q, lq, r, lr


@pytest.mark.parametrize("radius", [1, 2])
def test_kernel_equals_the_package(radius: int) -> None:
    """The batched kernel alone (no fallback) gives the package's cost to the bit, on every case."""
    cases = _cases(120, seed=radius)
    q, lq, r, lr = _pad(cases, seed=radius)
    got = _fastdtw._fastdtw_batch_kernel(q, lq, r, lr, radius)
    want = np.array([fastdtw(x, y, radius=radius, dist=2)[0] for x, y in cases])
    assert not np.isnan(got).any()
    assert (got == want).all(), np.flatnonzero(got != want)
    assert (fastdtw_cost_batch(q, lq, r, lr, radius) == want).all()


def test_degenerate_inputs() -> None:
    one = np.zeros((1, 3))
    many = np.arange(30, dtype=float).reshape(10, 3)
    same = np.ones((17, 3))  # every distance 0: ties in every cell
    flat = np.random.default_rng(3).normal(size=(23, 2))  # D = 2
    for x, y in [(one, one), (one, many), (many, one), (many, many), (same, many), (flat, flat[::-1])]:
        for radius in (1, 2, 3):
            assert fastdtw_cost(x, y, radius) == fastdtw(x, y, radius=radius, dist=2)[0]
    assert fastdtw_cost(many, many) == 0.0
    with pytest.raises(ValueError, match="empty"):
        fastdtw_cost(np.zeros((0, 3)), many)
    with pytest.raises(ValueError, match=r"\[n,D\]"):
        fastdtw_cost(np.zeros((4, 3)), np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"lr must lie in \[1, 10\]"):
        fastdtw_cost_batch(many[None], np.array([10]), many[None], np.array([11]))


def test_package_fallback(monkeypatch: pytest.MonkeyPatch) -> None:
    """Pairs the kernel hands back (NaN) and radius 0 go to the package; the other pairs keep the kernel's cost."""
    cases = _cases(6, seed=5)[:6]
    q, lq, r, lr = _pad(cases)
    want = np.array([fastdtw(x, y, radius=1, dist=2)[0] for x, y in cases])
    kernel = _fastdtw._fastdtw_batch_kernel

    def some_nan(*args):
        out = kernel(*args)
        out[::2] = np.nan
        return out

    monkeypatch.setattr(_fastdtw, "_fastdtw_batch_kernel", some_nan)
    assert (fastdtw_cost_batch(q, lq, r, lr, 1) == want).all()
    x, y = cases[0][0][:1], cases[0][1]  # radius 0: the package's own answer (it fails on most longer pairs)
    assert fastdtw_cost(x, y, 0) == fastdtw(x, y, radius=0, dist=2)[0]


def test_dtw_distance_batch_equals_the_package() -> None:
    """metrics.dtw_distance (fastdtw mode, one batched call) on padded torch batches, radius 1 and 2."""
    cases = _cases(32, seed=11)[:32]
    q, lq, r, lr = (torch.from_numpy(a) for a in _pad(cases, seed=11))
    for radius in (1, 2):
        got = M.dtw_distance(q, lq, r, lr, radius=radius, dedup=False)
        want = torch.tensor([fastdtw(x, y, radius=radius, dist=2)[0] for x, y in cases], dtype=torch.float64)
        assert got.dtype == torch.float64 and torch.equal(got, want)
    assert M.dtw_distance(q[:0], lq[:0], r[:0], lr[:0]).shape == (0,)


def test_metrics_ndtw_unchanged() -> None:
    """metrics.ndtw (fastdtw mode) equals exp(-package cost / (|R| 3 m)) on padded batches."""
    cases = _cases(16, seed=7)[:16]
    q, lq, r, lr = (torch.from_numpy(a) for a in _pad(cases, seed=7))
    got = M.ndtw(q, lq, r, lr, dedup=False)
    want = [np.exp(-fastdtw(x, y, radius=1, dist=2)[0] / (len(y) * 3.0)) for x, y in cases]
    assert torch.allclose(got, torch.tensor(want, dtype=torch.float64), rtol=1e-12, atol=0)


if __name__ == "__main__":
    pytest.main([__file__])
