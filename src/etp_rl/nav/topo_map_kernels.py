"""Numba kernels of ``TopoMap``: the per-candidate merge rules, Floyd–Warshall, node/ghost distances and the
planner's pair distances, over the map's own arrays.

Why: written in torch, one step's map update was a few hundred small tensor ops (a few µs each, whatever B is),
the largest share of ``TopoNavEnv``'s step on the MP3D graphs (up to 13 candidates per step). The kernels
work in place on numpy views of the ``TopoMap`` tensors and give bit-identical maps: distances are float32
fused multiply-add chains as torch's ``vector_norm`` computes them on CPU (``_numba_fma.norm32``), every min keeps the
first minimum, and the reservoir draws stay one ``torch.rand`` per candidate slot in the same order (merged rows
first, then new ghosts), drawn by the caller between :func:`slot_decide` and :func:`slot_observe`.
``tests/nav/test_topo_map_fast.py`` compares every kernel with the torch version it replaced.
"""

from __future__ import annotations

import numba
import numpy as np

from etp_rl._numba_fma import norm32

__all__ = ["mark_and_link", "slot_decide", "slot_observe", "floyd_warshall_into", "ghost_distances_into",
           "pair_features_into"]


@numba.njit(cache=True, nogil=True)
def mark_and_link(view_cand, adj, vis_pos, vis_n, idx, node, cand_pos, cand_view, cand_mask, radius, rest):
    """Flag the candidates' views, link candidates near another visited node, and mark the rest.

    ``view_cand`` [B,Nv,12] bool, ``adj`` [B,Nv,Nv] f32, ``vis_pos`` [B,Nv,3] f32, ``vis_n`` [B] (maps' arrays,
    written in place); ``idx``, ``node`` [K]; ``cand_pos`` [K,C,3] f32, ``cand_view`` [K,C], ``cand_mask`` [K,C];
    ``radius`` f32; ``rest`` [K,C] bool out: valid candidates not near a visited node (they go to the ghosts).
    """
    K, C = cand_mask.shape
    for k in range(K):
        i, n = idx[k], node[k]
        for c in range(C):
            rest[k, c] = False
            if not cand_mask[k, c]:
                continue
            view_cand[i, n, cand_view[k, c]] = True
            best, bj = np.float32(np.inf), 0
            for j in range(vis_n[i]):
                if j == n:
                    continue
                d = norm32(vis_pos[i, j, 0] - cand_pos[k, c, 0], vis_pos[i, j, 1] - cand_pos[k, c, 1],
                           vis_pos[i, j, 2] - cand_pos[k, c, 2])
                if d < best:
                    best, bj = d, j
            if best < radius:
                w = norm32(vis_pos[i, n, 0] - vis_pos[i, bj, 0], vis_pos[i, n, 1] - vis_pos[i, bj, 1],
                           vis_pos[i, n, 2] - vis_pos[i, bj, 2])
                w = min(w, adj[i, n, bj])
                adj[i, n, bj] = w
                adj[i, bj, n] = w
            else:
                rest[k, c] = True


@numba.njit(cache=True, nogil=True)
def slot_decide(c, rest, idx, cand_pos, g_alive, g_sum, g_cnt, g_obs, g_front, overflow, radius, sel_k, sel_g):
    """Candidate slot ``c`` of every map: merge into the nearest alive ghost within ``radius``, else open a new
    ghost in the first free slot (cleared here; a map without one counts an ``overflow``).

    Writes the rows to observe into ``sel_k`` / ``sel_g`` [K] (merged rows first, then new ghosts, each in row
    order: the order of the reservoir draws) and returns how many there are.
    """
    K = rest.shape[0]
    Ng = g_alive.shape[1]
    n_sel = 0
    new_k = np.empty(K, np.int64)
    n_new = 0
    for k in range(K):
        if not rest[k, c]:
            continue
        i = idx[k]
        px, py, pz = cand_pos[k, c, 0], cand_pos[k, c, 1], cand_pos[k, c, 2]
        best, bg = np.float32(np.inf), 0
        for g in range(Ng):
            if not g_alive[i, g]:
                continue
            cnt = max(g_cnt[i, g], np.float32(1.0))
            d = norm32(g_sum[i, g, 0] / cnt - px, g_sum[i, g, 1] / cnt - py, g_sum[i, g, 2] / cnt - pz)
            if d < best:
                best, bg = d, g
        if best < radius:
            sel_k[n_sel] = k
            sel_g[n_sel] = bg
            n_sel += 1
        else:
            new_k[n_new] = k
            n_new += 1
    for t in range(n_new):
        k = new_k[t]
        i = idx[k]
        slot = -1
        for g in range(Ng):
            if not g_alive[i, g]:
                slot = g
                break
        if slot < 0:
            overflow[i] += 1
            continue
        g_alive[i, slot] = True
        g_sum[i, slot, :] = 0
        g_cnt[i, slot] = 0
        g_obs[i, slot, :, :] = -1
        g_front[i, slot, :] = False
        sel_k[n_sel] = k
        sel_g[n_sel] = slot
        n_sel += 1
    return n_sel


@numba.njit(cache=True, nogil=True)
def slot_observe(c, n_sel, sel_k, sel_g, u, idx, node, cand_pos, cand_real, cand_view, g_sum, g_cnt, g_obs,
                 g_front, g_real):
    """One more observation of ghosts ``sel_g`` by candidate slot ``c`` of rows ``sel_k``: running sum and count,
    the (node, view) list (first ``M`` kept), the front flag, and the reservoir-sampled real position (draw
    ``u`` [n_sel] f32 in the same order)."""
    M = g_obs.shape[2]
    for t in range(n_sel):
        k, g = sel_k[t], sel_g[t]
        i = idx[k]
        cnt = g_cnt[i, g]
        for a in range(3):
            g_sum[i, g, a] += cand_pos[k, c, a]
        g_cnt[i, g] = cnt + np.float32(1.0)
        if cnt < M:
            m = np.int64(cnt)
            g_obs[i, g, m, 0] = node[k]
            g_obs[i, g, m, 1] = cand_view[k, c]
        g_front[i, g, node[k]] = True
        if u[t] * (cnt + np.float32(1.0)) < np.float32(1.0):
            for a in range(3):
                g_real[i, g, a] = cand_real[k, c, a]


# ------------------------------------------------------------------------------------------------ graph distances
@numba.njit(cache=True, nogil=True)
def floyd_warshall_into(w, n_used, d, hops):
    """All-pairs shortest paths of K graphs ``w`` [K,N,N] (inf: no edge, 0 diagonal) into ``d`` / ``hops``.

    Only the first ``n_used[k]`` nodes of graph k have edges (the rest stay inf off the diagonal). Same float32
    sums and the same ``alt < d - 1e-9`` rule as the batched torch pivots (a pivot's row and column do not change
    during its own pass, so updating in place gives the vectorised result).
    """
    K, N = w.shape[0], w.shape[1]
    eps = np.float32(1e-9)
    for k in range(K):
        for i in range(N):
            for j in range(N):
                x = w[k, i, j]
                d[k, i, j] = x
                hops[k, i, j] = np.float32(0.0) if i == j else (
                    np.float32(1.0 if x > 0 else 0.0) if np.isfinite(x) else np.float32(np.inf))
        n = n_used[k]
        for p in range(n):
            for i in range(n):
                dip = d[k, i, p]
                if not np.isfinite(dip):
                    continue
                for j in range(n):
                    alt = dip + d[k, p, j]
                    if alt < d[k, i, j] - eps:
                        d[k, i, j] = alt
                        hops[k, i, j] = hops[k, i, p] + hops[k, p, j]


@numba.njit(cache=True, nogil=True)
def ghost_distances_into(sp, fd, alive, n_used, vg, vg_front, gg):
    """Node→ghost through the best front, ``vg[v,g] = min_f sp[v,f] + fd[g,f]`` (``vg_front`` its first argmin),
    and ghost→ghost ``gg[g1,g2] = min_f fd[g1,f] + vg[f,g2]`` (0 on an alive ghost's diagonal) for K maps.

    ``sp`` [K,Nv,Nv], ``fd`` [K,Ng,Nv] (inf where f is not a front of g, and for dead ghosts), ``alive`` [K,Ng];
    outputs full size. Only the fronts (finite ``fd``) of alive ghosts enter the mins: every other term is inf.
    """
    K, Nv, Ng = fd.shape[0], fd.shape[2], fd.shape[1]
    inf = np.float32(np.inf)
    fronts = np.empty((Ng, Nv), np.int64)  # per ghost: its fronts (finite fd), ascending
    n_fronts = np.zeros(Ng, np.int64)
    for k in range(K):
        n = n_used[k]
        vg[k] = inf
        vg_front[k] = 0
        gg[k] = inf
        for g in range(Ng):
            n_fronts[g] = 0
            if alive[k, g]:
                for f in range(n):
                    if np.isfinite(fd[k, g, f]):
                        fronts[g, n_fronts[g]] = f
                        n_fronts[g] += 1
        for g in range(Ng):
            for v in range(n):
                if not alive[k, g]:
                    break
                best, bf = inf, 0
                for t in range(n_fronts[g]):
                    f = fronts[g, t]
                    x = sp[k, v, f] + fd[k, g, f]
                    if x < best:
                        best, bf = x, f
                vg[k, v, g] = best
                vg_front[k, v, g] = bf
        for g1 in range(Ng):
            if not alive[k, g1]:
                continue
            for g2 in range(Ng):
                if not alive[k, g2]:
                    continue
                best = inf
                for t in range(n_fronts[g1]):
                    f = fronts[g1, t]
                    x = fd[k, g1, f] + vg[k, f, g2]
                    if x < best:
                        best = x
                gg[k, g1, g2] = best
            gg[k, g1, g1] = 0.0


@numba.njit(cache=True, nogil=True)
def pair_features_into(sp, hops, vg, vg_front, gg, cur, vis_n, alive, max_dist, pair, d_graph, n_steps):
    """Planner pair distances and the current node's graph distances / hop counts for K maps.

    ``pair`` [K,N,N] (N = 1 + Nv + Ng; STOP row/col and padding 0) = ``min(d, max_dist) / max_dist`` with
    unreachable pairs at ``max_dist``; ``d_graph`` / ``n_steps`` [K,Nv+Ng] from node ``cur[k]``: distances and
    nodes on the path (visited: hops + 1; ghost: hops to its best front + 2), inf where unreachable.
    """
    K, Nv, Ng = vg.shape[0], vg.shape[1], vg.shape[2]
    for k in range(K):
        pair[k] = 0.0
        nv = vis_n[k]
        for a in range(Nv + Ng):
            ra = a < nv if a < Nv else alive[k, a - Nv]
            if not ra:
                continue
            for b in range(Nv + Ng):
                rb = b < nv if b < Nv else alive[k, b - Nv]
                if not rb:
                    continue
                if a < Nv:
                    x = sp[k, a, b] if b < Nv else vg[k, a, b - Nv]
                else:
                    x = vg[k, b, a - Nv] if b < Nv else gg[k, a - Nv, b - Nv]
                if not np.isfinite(x):
                    x = max_dist
                pair[k, 1 + a, 1 + b] = min(x, max_dist) / max_dist
        c = cur[k]
        for v in range(Nv):
            d_graph[k, v] = sp[k, c, v]
            n_steps[k, v] = hops[k, c, v] + np.float32(1.0)
        for g in range(Ng):
            d_graph[k, Nv + g] = vg[k, c, g]
            n_steps[k, Nv + g] = hops[k, c, vg_front[k, c, g]] + np.float32(2.0)
