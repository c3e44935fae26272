"""FastDTW (Salvador & Chan 2007) as one numba kernel over a batch of pairs, bit-equal to the ``fastdtw`` 0.3.4 package.

Why: ``metrics.dtw_distance(dtw="fastdtw")`` reproduces the leaderboards' radius-1 FastDTW (docs/conventions.md §4.2), and the
package's pure-Python version (its Cython extension is not built here) spends ~26 µs per DTW cell, mostly in a
``numpy.linalg.norm`` call per cell. At episode end on the MP3D graphs that was a third of ``TopoNavEnv``'s time,
and still ~20% with a per-pair pure-Python port; here the whole batch of finished episodes is one call.

Same algorithm, step for step: coarsen both series by averaging pairs (an odd last point dropped), recurse until
a series has fewer than ``radius + 2`` points (then full DTW), project the coarse path onto the finer grid with
``radius`` cells of slack, DTW inside that window. The recursion is unrolled (all coarsened levels are built
first, the coarsest is solved by full DTW, then each finer level inside the window of the one below). What
differs is only the bookkeeping: the window is one ``[lo, hi)`` column interval per row (the package's window is
exactly such a run per row, see :func:`_expand_window`), and the DP keeps two rows plus a parent code per cell,
with the package's tie order (up, left, diagonal: the first minimum wins).

Point distance: the package's ``np.linalg.norm(a - b, 2)`` is ``sqrt(dot(d, d))``, and OpenBLAS's ``ddot`` for
short vectors is a loop of fused multiply-adds, so ``sqrt(fma(d2, d2, fma(d1, d1, d0 * d0)))`` (``fma64`` is
``llvm.fma``: one rounding) is what matches it; the plain ``d0*d0 + d1*d1 + d2*d2`` differs in the last bit in
~10% of pairs. ``tests/test_metrics_fastdtw.py`` checks the costs against the package with ``==``, so a BLAS
that sums differently would show there. Pairs the interval bookkeeping cannot represent (never seen on random
or degenerate inputs), ``radius < 1`` and non-finite costs go to the package itself.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from etp_rl._numba_fma import fma64

__all__ = ["fastdtw_cost", "fastdtw_cost_batch"]


@numba.njit(cache=True, nogil=True)
def _point_dist(x, i, y, j):
    """``np.linalg.norm(x[i] - y[j], 2)`` to the bit (sqrt of a sequential fused dot)."""
    d = x[i, 0] - y[j, 0]
    s = d * d
    for k in range(1, x.shape[1]):
        d = x[i, k] - y[j, k]
        s = fma64(d, d, s)
    return math.sqrt(s)


@numba.njit(cache=True, nogil=True)
def _window_dtw(x, y, lo, hi, par, prev, cur, rmin, rmax, want_path):
    """DTW of ``x`` [n,D], ``y`` [m,D] inside the per-row column intervals ``[lo[i], hi[i])``.

    Returns the cost (NaN if the path would leave the window: then the pair goes to the package). With
    ``want_path`` the optimal path (``fastdtw.__dtw``'s) is traced back and summarised as its first and last
    column per row, ``rmin`` / ``rmax`` [n]. ``par`` [≥n, ≥m] int8 holds parent codes (0 up, 1 left, 2 diagonal),
    ``prev`` / ``cur`` [≥m+1] are scratch rows of D (D indices shifted by one: D[0, 0] = 0 is the virtual start).
    """
    n, m = x.shape[0], y.shape[0]
    for j in range(m + 1):
        prev[j] = math.inf
        cur[j] = math.inf
    prev[0] = 0.0
    plo, phi = 0, 1  # the range of prev written by its row (kept all-inf elsewhere)
    for i in range(n):
        a, b = lo[i], hi[i]
        left = math.inf
        for j in range(a, b):
            dt = _point_dist(x, i, y, j)
            best = prev[j + 1] + dt
            code = 0
            v = left + dt
            if v < best:
                best = v
                code = 1
            v = prev[j] + dt
            if v < best:
                best = v
                code = 2
            cur[j + 1] = best
            par[i, j] = code
            left = best
        for j in range(plo, phi):  # prev becomes the next row's scratch: back to all-inf
            prev[j] = math.inf
        prev, cur = cur, prev
        plo, phi = a + 1, b + 1
    cost = prev[m]
    if want_path:
        i, j = n, m
        while i > 0 and j > 0:
            ci, cj = i - 1, j - 1
            if cj < lo[ci] or cj >= hi[ci]:
                return math.nan
            rmin[ci] = min(rmin[ci], cj)
            rmax[ci] = max(rmax[ci], cj)
            code = par[ci, cj]
            if code == 0:
                i -= 1
            elif code == 1:
                j -= 1
            else:
                i -= 1
                j -= 1
        if i != 0 or j != 0:
            return math.nan
    return cost


@numba.njit(cache=True, nogil=True)
def _expand_window(rmin, rmax, n_coarse, n, m, radius, lo, hi):
    """``fastdtw.__expand_window`` as per-row intervals ``lo`` / ``hi`` [n]; False if a row cannot be one.

    The package grows the coarse path by a (2r+1)² square, maps each coarse cell to its 2×2 fine cells and keeps,
    per fine row, the run of window cells found scanning from the previous row's first column. A DTW path moves by
    at most one column per row, so coarse row a's cells are the interval [min j − r, max j + r] over the path cells
    of rows a−r..a+r (``rmin`` / ``rmax`` per coarse row); both ends grow with a, hence the run is the whole clipped
    interval, unless it starts left of the previous row's start or is empty (then False: the package decides).
    """
    prev_lo = 0
    for i in range(n):
        a = i // 2
        r0, r1 = max(a - radius, 0), min(a + radius, n_coarse - 1)
        if r0 > r1:
            return False
        jl, jh = rmin[r0], rmax[r0]
        for k in range(r0 + 1, r1 + 1):
            jl = min(jl, rmin[k])
            jh = max(jh, rmax[k])
        start, stop = max(2 * (jl - radius), 0), min(2 * (jh + radius) + 2, m)
        if start >= stop or start < prev_lo:
            return False
        lo[i], hi[i] = start, stop
        prev_lo = start
    return True


@numba.njit(cache=True, nogil=True)
def _coarsen(src, n, dst):
    """``fastdtw.__reduce_by_half``: dst[i] = (src[2i] + src[2i+1]) / 2 for i < n // 2."""
    for i in range(n // 2):
        for k in range(src.shape[1]):
            dst[i, k] = (src[2 * i, k] + src[2 * i + 1, k]) / 2


@numba.njit(cache=True, nogil=True)
def _fastdtw_batch_kernel(q, lq, r, lr, radius):
    """FastDTW cost [B] of q[b, :lq[b]] against r[b, :lr[b]]; NaN where the package must decide."""
    B, T, D = q.shape
    R = r.shape[1]
    out = np.empty(B)
    xs = np.empty((2 * T + 1, D))  # all levels of one pair, finest first
    ys = np.empty((2 * R + 1, D))
    par = np.zeros((T, R), dtype=np.int8)
    prev, cur = np.empty(R + 1), np.empty(R + 1)
    lo, hi = np.empty(T, dtype=np.int64), np.empty(T, dtype=np.int64)
    rmin, rmax = np.empty(T, dtype=np.int64), np.empty(T, dtype=np.int64)
    nx = np.empty(64, dtype=np.int64)  # level sizes and offsets into xs / ys
    ny = np.empty(64, dtype=np.int64)
    ox = np.empty(64, dtype=np.int64)
    oy = np.empty(64, dtype=np.int64)
    for b in range(B):
        n, m = lq[b], lr[b]
        xs[:n] = q[b, :n]
        ys[:m] = r[b, :m]
        nx[0], ny[0], ox[0], oy[0] = n, m, 0, 0
        top = 0  # coarsest level
        while nx[top] >= radius + 2 and ny[top] >= radius + 2:
            ox[top + 1], oy[top + 1] = ox[top] + nx[top], oy[top] + ny[top]
            nx[top + 1], ny[top + 1] = nx[top] // 2, ny[top] // 2
            _coarsen(xs[ox[top]:], nx[top], xs[ox[top + 1]:])
            _coarsen(ys[oy[top]:], ny[top], ys[oy[top + 1]:])
            top += 1
        cost = math.nan
        for lev in range(top, -1, -1):
            a, c = nx[lev], ny[lev]
            x, y = xs[ox[lev]:ox[lev] + a], ys[oy[lev]:oy[lev] + c]
            if lev == top:
                lo[:a] = 0
                hi[:a] = c
            elif not _expand_window(rmin, rmax, nx[lev + 1], a, c, radius, lo, hi):
                cost = math.nan
                break
            rmin[:a] = c
            rmax[:a] = -1
            cost = _window_dtw(x, y, lo, hi, par, prev, cur, rmin, rmax, lev > 0)
            if math.isnan(cost):
                break
        out[b] = cost
    return out


def fastdtw_cost_batch(q: np.ndarray, lq: np.ndarray, r: np.ndarray, lr: np.ndarray, radius: int = 1) -> np.ndarray:
    """FastDTW costs [B] of padded point series: q[b, :lq[b]] against r[b, :lr[b]] (Euclidean point distance).

    Args:
        q: ``[B, T, D]`` series (cast to float64), valid up to ``lq`` ``[B]`` (each in [1, T]).
        r: ``[B, R, D]`` series, valid up to ``lr`` ``[B]`` (each in [1, R]).
        radius: FastDTW radius (1 = the leaderboards').

    Returns:
        ``[B]`` float64, each equal to ``fastdtw.fastdtw(q[b, :lq[b]], r[b, :lr[b]], radius=radius, dist=2)[0]``:
        one numba call for the batch; ``radius < 1``, the rare pairs the kernel hands back (NaN) and non-finite
        inputs go to the package.
    """
    q = np.ascontiguousarray(q, dtype=np.float64)
    r = np.ascontiguousarray(r, dtype=np.float64)
    lq = np.ascontiguousarray(lq, dtype=np.int64)
    lr = np.ascontiguousarray(lr, dtype=np.int64)
    if q.ndim != 3 or r.ndim != 3 or q.shape[0] != r.shape[0] or q.shape[2] != r.shape[2] or q.shape[2] < 1:
        raise ValueError(f"fastdtw_cost_batch: expected [B,T,D] and [B,R,D] series, got {q.shape} and {r.shape}")
    for name, lengths, size in (("lq", lq, q.shape[1]), ("lr", lr, r.shape[1])):
        if lengths.shape != (q.shape[0],):
            raise ValueError(f"fastdtw_cost_batch: {name} must be [{q.shape[0]}], got {lengths.shape}")
        if lengths.size and (lengths.min() < 1 or lengths.max() > size):
            raise ValueError(f"fastdtw_cost_batch: {name} must lie in [1, {size}] (empty series?), got {lengths}")
    if radius >= 1:
        out = _fastdtw_batch_kernel(q, lq, r, lr, int(radius))
    else:
        out = np.full(q.shape[0], math.nan)
    redo = np.flatnonzero(~np.isfinite(out))
    if redo.size:
        from fastdtw import fastdtw

        for b in redo.tolist():
            out[b] = fastdtw(q[b, : lq[b]], r[b, : lr[b]], radius=radius, dist=2)[0]
    return out


def fastdtw_cost(x: np.ndarray, y: np.ndarray, radius: int = 1) -> float:
    """FastDTW cost of two point series ``x`` [n,D], ``y`` [m,D]: ``fastdtw.fastdtw(x, y, radius, dist=2)[0]``."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if x.ndim != 2 or y.ndim != 2 or x.shape[1] != y.shape[1]:
        raise ValueError(f"fastdtw_cost: expected [n,D] and [m,D] series, got {x.shape} and {y.shape}")
    if len(x) == 0 or len(y) == 0:
        raise ValueError("fastdtw_cost: empty series")
    one = np.ones(1, dtype=np.int64)
    return float(fastdtw_cost_batch(x[None], one * len(x), y[None], one * len(y), radius)[0])
