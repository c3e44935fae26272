"""Geodesic distances and shortest paths on the occupancy grid inflated by the agent radius.

Free cells (clearance >= radius) form a 16-connected graph (orthogonal, diagonal and knight moves, each only
where the cells it sweeps are free) with Euclidean edge lengths, so grid distances are within ~3% of the true
any-angle geodesic (8-connected grids are off by up to 8%). Distance fields from the goal cell are cached per
goal cell; unreachable points get ``inf``.

* Distances (``distance``, ``batched_distance``, ``distance_field_of_cell``) come from ``_dijkstra_classes``, a
  numba Dijkstra that exploits the graph's three edge lengths (1, sqrt 2, sqrt 5 cells): one FIFO queue per
  length is already sorted, so the next node is the smallest of three queue heads (O(E), no heap; ~2x faster
  than scipy here). The distance Dijkstra computes does not depend on the pop order among ties (the float64
  sums are monotone), so the fields equal scipy's bit for bit (checked in
  ``tests/sim/test_house_geodesic_batched.py``).
* Shortest paths (``field``: distances + predecessors) use ``scipy.sparse.csgraph.dijkstra`` (directed: the
  graph holds both directions of every edge; same result as the undirected mode without its per-call
  symmetrisation); they follow the predecessors and are then string-pulled (line of sight on the grid).

``batched_distance`` answers many agents' queries (different houses and goals) with vectorised cell lookups.
"""

from __future__ import annotations

from collections import OrderedDict

import numba
import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from etp_rl.sim.house.occupancy import OccupancyGrid

__all__ = ["GeodesicGrid", "batched_distance"]

_MOVES = [(1, 0), (0, 1), (1, 1), (1, -1), (2, 1), (1, 2), (2, -1), (1, -2)]
# one LRU of distance fields shared by every GeodesicGrid: (grid id, goal cell) -> [float32 dist, int32 pred or
# None until a shortest path needs it]; ~0.2-0.4 MB per field at 5 cm cells, so 512 fields stay under ~200 MB
FIELD_CACHE_SIZE = 512
_FIELDS: OrderedDict[tuple[int, int], list] = OrderedDict()


@numba.njit(cache=True)
def _dijkstra_classes(indptr, indices, wclass, wvals, qoff, src):  # pragma: no cover - compiled
    """Float64 distances [n] from ``src`` over a CSR graph whose edge lengths take the few values ``wvals``
    [C] (``wclass`` [E]: each edge's index into them; ``qoff`` [C+1]: queue offsets, class c has
    ``qoff[c+1] - qoff[c]`` edges). Label-setting Dijkstra with one FIFO per class: the keys pushed to a class
    queue are ``d(u) + w_c`` for nodes u settled in increasing order, so each queue is sorted and the next
    node is the smallest live head (stale entries skipped); each edge is relaxed once, so a queue never holds
    more than its class's edges."""
    n = indptr.shape[0] - 1
    C = wvals.shape[0]
    dist = np.full(n, np.inf)
    done = np.zeros(n, np.bool_)
    qnode = np.empty(qoff[C], np.int64)
    qkey = np.empty(qoff[C], np.float64)
    head = qoff[:C].copy()
    tail = qoff[:C].copy()
    dist[src] = 0.0
    u, du = src, 0.0
    while u >= 0:
        done[u] = True
        for e in range(indptr[u], indptr[u + 1]):
            v = indices[e]
            if done[v]:
                continue
            c = wclass[e]
            nd = du + wvals[c]
            if nd < dist[v]:
                dist[v] = nd
                qnode[tail[c]] = v
                qkey[tail[c]] = nd
                tail[c] += 1
        u = -1
        while True:  # the smallest live head over the class queues
            best, bc = np.inf, -1
            for c in range(C):
                if head[c] < tail[c] and qkey[head[c]] < best:
                    best, bc = qkey[head[c]], c
            if bc < 0:
                break
            v = qnode[head[bc]]
            head[bc] += 1
            if not done[v] and best == dist[v]:
                u, du = v, best
                break
    return dist


class GeodesicGrid:
    """Geodesics of one house for one agent radius.

    Args:
        grid: the house's occupancy grid.
        radius: agent radius in metres.

    Distance fields are cached per goal cell in a module-wide LRU (``FIELD_CACHE_SIZE`` fields in all).
    """

    def __init__(self, grid: OccupancyGrid, radius: float) -> None:
        self.grid = grid
        self.radius = float(radius)
        self.free = grid.free(radius)
        nx, nz = self.free.shape
        self.shape = (nx, nz)
        idx = np.arange(nx * nz).reshape(nx, nz)
        rows, cols, w = [], [], []
        f = self.free
        for di, dj in _MOVES:
            # cells swept by the move (both endpoints and, for diagonal/knight moves, the cells beside the line)
            ok = np.zeros_like(f)
            si = slice(max(0, -di), nx - max(0, di))
            sj = slice(max(0, -dj), nz - max(0, dj))
            ti = slice(max(0, di), nx - max(0, -di))
            tj = slice(max(0, dj), nz - max(0, -dj))
            ok[si, sj] = f[si, sj] & f[ti, tj]
            for ci, cj in _swept(di, dj):
                sh = np.zeros_like(f)
                ai = slice(max(0, -ci), nx - max(0, ci))
                aj = slice(max(0, -cj), nz - max(0, cj))
                bi = slice(max(0, ci), nx - max(0, -ci))
                bj = slice(max(0, cj), nz - max(0, -cj))
                sh[ai, aj] = f[bi, bj]
                ok &= sh
            a = idx[si, sj][ok[si, sj]]
            b = a + di * nz + dj
            length = grid.cell_m * float(np.hypot(di, dj))
            rows += [a, b]
            cols += [b, a]
            w += [np.full(a.shape, length), np.full(a.shape, length)]
        # float32 edge lengths, stored as float64 (the same values): dijkstra works in float64 and would
        # otherwise convert the whole matrix on every call
        self.graph = csr_matrix((np.concatenate(w).astype(np.float32), (np.concatenate(rows), np.concatenate(cols))),
                                shape=(nx * nz, nx * nz)).astype(np.float64)
        # the few distinct edge lengths and each edge's class (``_dijkstra_classes``)
        self._wvals, wclass = np.unique(self.graph.data, return_inverse=True)
        self._wclass = wclass.astype(np.int8).reshape(-1)
        self._qoff = np.concatenate([[0], np.cumsum(np.bincount(self._wclass, minlength=len(self._wvals)))])
        self._qoff = self._qoff.astype(np.int64)
        # nearest free cell of every cell (to snap points that sit in a blocked cell)
        _, (ni, nj) = ndimage.distance_transform_edt(~self.free, return_indices=True)
        self._snap = (ni * nz + nj).reshape(-1)

    # ------------------------------------------------------------------ cells
    def cell_index(self, xz: np.ndarray) -> np.ndarray:
        """Flat cell index [N] of world points ``xz`` [N,2], snapped to the nearest free cell."""
        i, j = self.grid.cell_of(xz[:, 0], xz[:, 1])
        return self._snap[i * self.shape[1] + j]

    def field(self, goal_xz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance field [nx*nz] (inf unreachable) and predecessors from the cell of ``goal_xz`` [2]."""
        return self.field_of_cell(int(self.cell_index(np.asarray(goal_xz, np.float64).reshape(1, 2))[0]))

    def field_of_cell(self, g: int) -> tuple[np.ndarray, np.ndarray]:
        """``field`` from the flat (free, snapped) goal cell ``g``: float32 distances [nx*nz], int32 preds."""
        f = self._cached(g)
        if f is None or f[1] is None:
            # directed: the matrix already holds both directions of every edge (see the module docstring)
            d, pred = dijkstra(self.graph, directed=True, indices=g, return_predecessors=True)
            d[~self.free.reshape(-1)] = np.inf
            if f is None:
                f = self._store(g, d.astype(np.float32))
            f[1] = pred.astype(np.int32)  # (a cached distance field is kept: the same values)
        return f[0], f[1]

    def distance_field_of_cell(self, g: int) -> np.ndarray:
        """Float32 distances [nx*nz] (inf unreachable or blocked) from the flat goal cell ``g`` (no preds)."""
        f = self._cached(g)
        if f is None:
            d = _dijkstra_classes(self.graph.indptr, self.graph.indices, self._wclass, self._wvals, self._qoff,
                                  int(g))
            d[~self.free.reshape(-1)] = np.inf
            f = self._store(g, d.astype(np.float32))
        return f[0]

    def _cached(self, g: int) -> list | None:
        key = (id(self), g)
        f = _FIELDS.get(key)
        if f is not None:
            _FIELDS.move_to_end(key)
        return f

    def _store(self, g: int, d: np.ndarray) -> list:
        _FIELDS[(id(self), g)] = f = [d, None]
        while len(_FIELDS) > FIELD_CACHE_SIZE:
            _FIELDS.popitem(last=False)
        return f

    def __del__(self) -> None:
        for key in [k for k in _FIELDS if k[0] == id(self)]:
            _FIELDS.pop(key, None)

    def distance(self, points_xz: np.ndarray, goal_xz: np.ndarray) -> np.ndarray:
        """Geodesic distance [N] from ``points_xz`` [N,2] to ``goal_xz`` [2] (inf where unreachable).

        The grid distance between the two (snapped) cells, plus the offsets of the points from their cell
        centres, so two points in one cell get their straight-line distance.
        """
        pts = np.asarray(points_xz, np.float64).reshape(-1, 2)
        goal = np.asarray(goal_xz, np.float64).reshape(2)
        c = self.cell_index(pts)
        gc = int(self.cell_index(goal[None])[0])
        d = self.distance_field_of_cell(gc)
        out = d[c].astype(np.float64)
        same = c == gc
        out[same] = np.hypot(pts[same, 0] - goal[0], pts[same, 1] - goal[1])
        return out

    def is_free_segment(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the straight segment a->b (world xz) stays in free cells."""
        n = max(2, int(np.ceil(np.hypot(*(b - a)) / (0.5 * self.grid.cell_m))) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        p = a[None] * (1 - t) + b[None] * t
        i, j = self.grid.cell_of(p[:, 0], p[:, 1])
        return bool(self.free[i, j].all())

    def shortest_path(self, a_xz: np.ndarray, b_xz: np.ndarray) -> np.ndarray:
        """Shortest path [P,2] (world xz) from ``a`` to ``b``, string-pulled; empty [0,2] if unreachable."""
        a = np.asarray(a_xz, np.float64).reshape(2)
        b = np.asarray(b_xz, np.float64).reshape(2)
        d, pred = self.field(b)
        ca = int(self.cell_index(a[None])[0])
        if not np.isfinite(d[ca]):
            return np.zeros((0, 2))
        cells = [ca]
        while pred[cells[-1]] >= 0:
            cells.append(int(pred[cells[-1]]))
        cells = np.asarray(cells)
        ci, cj = np.divmod(cells, self.shape[1])
        x, z = self.grid.centre_of(ci, cj)
        pts = np.concatenate([a[None], np.stack([x, z], 1)[1:-1], b[None]], axis=0)
        return _string_pull(pts, self.is_free_segment)


def batched_distance(geos: list[GeodesicGrid], points_xz: np.ndarray, goals_xz: np.ndarray) -> np.ndarray:
    """``geos[k].distance(points_xz[k], goals_xz[k])`` for every k, in one go: [K,P] float64.

    Args:
        geos: K geodesic grids (one per agent; repeats allowed, any mix of houses).
        points_xz: [K,P,2] world points; goals_xz: [K,2] goals.

    The cell lookups (floor, clip, same-cell offsets) are vectorised over all agents; only the two gathers
    (snap table, distance field) run per agent. Same float64 arithmetic as :meth:`GeodesicGrid.distance`.
    """
    pts = np.asarray(points_xz, np.float64)
    goal = np.asarray(goals_xz, np.float64)
    K, P = pts.shape[:2]
    if len(geos) != K or goal.shape != (K, 2) or pts.shape != (K, P, 2):
        raise ValueError(f"batched_distance: {len(geos)} grids, points {pts.shape}, goals {goal.shape}; "
                         f"need K grids, [K,P,2] and [K,2]")
    if K == 0:
        return np.zeros((0, P))
    ox = np.array([g.grid.origin[0] for g in geos])[:, None]
    oz = np.array([g.grid.origin[1] for g in geos])[:, None]
    cm = np.array([g.grid.cell_m for g in geos])[:, None]
    nx = np.array([g.shape[0] for g in geos])[:, None]
    nz = np.array([g.shape[1] for g in geos])[:, None]
    # OccupancyGrid.cell_of, for the points [K,P] and the goals [K,1] of every agent at once
    xz = np.concatenate([pts, goal[:, None]], axis=1)  # [K,P+1,2]
    i = np.clip(np.floor((xz[..., 0] - ox) / cm).astype(np.int64), 0, nx - 1)
    j = np.clip(np.floor((xz[..., 1] - oz) / cm).astype(np.int64), 0, nz - 1)
    flat = i * nz + j
    cells = np.empty((K, P + 1), np.int64)
    dist = np.empty((K, P), np.float32)
    for k, g in enumerate(geos):  # per agent: two gathers (its snap table and its goal's distance field)
        cells[k] = g._snap[flat[k]]
        dist[k] = g.distance_field_of_cell(int(cells[k, P]))[cells[k, :P]]
    out = dist.astype(np.float64)
    same = cells[:, :P] == cells[:, P:]
    if same.any():
        kk, pp = np.nonzero(same)
        out[kk, pp] = np.hypot(pts[kk, pp, 0] - goal[kk, 0], pts[kk, pp, 1] - goal[kk, 1])
    return out


def _swept(di: int, dj: int) -> list[tuple[int, int]]:
    """Offsets of the cells a (di, dj) move passes beside (so it cannot cut a blocked corner)."""
    if abs(di) + abs(dj) == 1:
        return []
    if abs(di) == 1 and abs(dj) == 1:
        return [(di, 0), (0, dj)]
    if abs(di) == 2:
        s = 1 if di > 0 else -1
        return [(s, 0), (s, dj), (2 * s, 0), (0, dj)]
    s = 1 if dj > 0 else -1
    return [(0, s), (di, s), (0, 2 * s), (di, 0)]


def _string_pull(pts: np.ndarray, free_segment) -> np.ndarray:
    """Greedy line-of-sight simplification of a polyline [P,2]."""
    if len(pts) <= 2:
        return pts
    out = [pts[0]]
    i = 0
    while i < len(pts) - 1:
        j = len(pts) - 1
        while j > i + 1 and not free_segment(pts[i], pts[j]):
            j = (i + j) // 2 if j - i > 8 else j - 1
        out.append(pts[j])
        i = j
    return np.asarray(out)
