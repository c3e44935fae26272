"""FastDTW (Salvador & Chan 2007) re-implemented to give the ``fastdtw`` 0.3.4 package's result, ~20× faster.

Why: ``metrics.dtw_distance(dtw="fastdtw")`` reproduces the leaderboards' radius-1 FastDTW (spec §4.2), and the
package's pure-Python version (its Cython extension is not built here) spends ~26 µs per DTW cell, mostly in a
``numpy.linalg.norm`` call per cell: at episode end it was a third of ``TopoNavEnv``'s time on the MP3D graphs.

Same algorithm, step for step: coarsen both series by averaging pairs (an odd last point dropped), recurse until
a series has fewer than ``radius + 2`` points (then full DTW), project the coarse path onto the finer grid with
``radius`` cells of slack, DTW inside that window. What differs is only the bookkeeping: the window is built as
one ``[lo, hi)`` column interval per row (the package's window is exactly such a run per row, see
:func:`_expand_window`), the point distances of a level are one batched ``matmul`` (bit-identical to the
package's per-pair ``sqrt(d·d)`` on this machine), and the DP runs over plain Python floats with the package's
tie order (up, left, diagonal: the first minimum wins). ``tests/test_metrics_fastdtw.py`` checks costs against
the package on random and degenerate series (equal to 1e-12 relative; bit-equal in practice).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["fastdtw_cost"]

_INF = math.inf


def _cdist(x: np.ndarray, y: np.ndarray) -> list[list[float]]:
    """Euclidean distances [n][m] as nested lists, computed like ``np.linalg.norm(a - b, 2)`` (sqrt of a dot)."""
    d = x[:, None, :] - y[None, :, :]
    return np.sqrt(np.matmul(d[..., None, :], d[..., :, None]))[..., 0, 0].tolist()


def _dtw(x: np.ndarray, y: np.ndarray, lo: list[int] | None, hi: list[int] | None
         ) -> tuple[float, list[tuple[int, int]]]:
    """DTW inside a window of per-row column intervals ``[lo[i], hi[i])`` (None: the full grid).

    Returns ``(cost, path)`` with the path as (i, j) cells from (0, 0) to (n-1, m-1), like ``fastdtw.__dtw``.
    """
    n, m = len(x), len(y)
    if lo is None:
        lo, hi = [0] * n, [m] * n
    c = _cdist(x, y)
    prev = [_INF] * (m + 1)  # D[i-1, 0..m] (D indices are shifted by one: D[0, 0] = 0 is the virtual start)
    prev[0] = 0.0
    parents: list[list[int]] = []  # per row: codes of the row's window cells (0 up, 1 left, 2 diagonal)
    for i in range(n):
        ci, a, b = c[i], lo[i], hi[i]
        cur = [_INF] * (m + 1)
        par = [0] * (b - a)
        left = _INF
        for j in range(a, b):
            dt = ci[j]
            best = prev[j + 1] + dt
            code = 0
            v = left + dt
            if v < best:
                best, code = v, 1
            v = prev[j] + dt
            if v < best:
                best, code = v, 2
            cur[j + 1] = best
            par[j - a] = code
            left = best
        parents.append(par)
        prev = cur
    cost = prev[m]
    path = []
    i, j = n, m  # D indices
    while not (i == 0 and j == 0):
        path.append((i - 1, j - 1))
        code = parents[i - 1][j - 1 - lo[i - 1]]
        if code == 0:
            i -= 1
        elif code == 1:
            j -= 1
        else:
            i, j = i - 1, j - 1
    path.reverse()
    return cost, path


def _expand_window(path: list[tuple[int, int]], n: int, m: int, radius: int) -> tuple[list[int], list[int]] | None:
    """``fastdtw.__expand_window`` as per-row intervals; None if a row would be empty (then use the package).

    The package grows the coarse path by a (2r+1)² square, maps each coarse cell to its 2×2 fine cells and keeps,
    per fine row, the run of window cells found scanning from the previous row's first column. A DTW path moves by
    at most one column per row, so coarse row a's cells are the interval [min j − r, max j + r] over the path cells
    of rows a−r..a+r; both ends grow with a, hence the run is the whole clipped interval.
    """
    nc = (n + 1) // 2 + radius + 1  # coarse rows that can matter
    rmin = [m] * nc
    rmax = [-1] * nc
    for i, j in path:
        if j < rmin[i]:
            rmin[i] = j
        if j > rmax[i]:
            rmax[i] = j
    n_path_rows = path[-1][0] + 1
    lo: list[int] = []
    hi: list[int] = []
    for i in range(n):
        a = i // 2
        r0, r1 = max(a - radius, 0), min(a + radius, n_path_rows - 1)
        if r0 > r1:
            return None
        jl = min(rmin[r0:r1 + 1]) - radius
        jh = max(rmax[r0:r1 + 1]) + radius
        start, stop = max(2 * jl, 0), min(2 * jh + 2, m)
        if start >= stop or (lo and start < lo[-1]):
            return None
        lo.append(start)
        hi.append(stop)
    return lo, hi


def _fastdtw(x: np.ndarray, y: np.ndarray, radius: int) -> tuple[float, list[tuple[int, int]]] | None:
    if len(x) < radius + 2 or len(y) < radius + 2:
        return _dtw(x, y, None, None)
    nx, ny = len(x) - len(x) % 2, len(y) - len(y) % 2
    xs = (x[0:nx:2] + x[1:nx:2]) / 2
    ys = (y[0:ny:2] + y[1:ny:2]) / 2
    sub = _fastdtw(xs, ys, radius)
    if sub is None:
        return None
    win = _expand_window(sub[1], len(x), len(y), radius)
    if win is None:
        return None
    return _dtw(x, y, *win)


def fastdtw_cost(x: np.ndarray, y: np.ndarray, radius: int = 1) -> float:
    """FastDTW cost of two point series ``x`` [n,D], ``y`` [m,D] (float64, Euclidean point distance).

    Equals ``fastdtw.fastdtw(x, y, radius=radius, dist=2)[0]`` (``radius`` ≥ 1; radius 0 and any case the
    interval bookkeeping cannot represent are handed to the package itself).
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    y = np.ascontiguousarray(y, dtype=np.float64)
    if x.ndim != 2 or y.ndim != 2 or x.shape[1] != y.shape[1]:
        raise ValueError(f"fastdtw_cost: expected [n,D] and [m,D] series, got {x.shape} and {y.shape}")
    if len(x) == 0 or len(y) == 0:
        raise ValueError("fastdtw_cost: empty series")
    res = _fastdtw(x, y, radius) if radius >= 1 else None
    if res is None:
        from fastdtw import fastdtw

        return float(fastdtw(x, y, radius=radius, dist=2)[0])
    return float(res[0])
