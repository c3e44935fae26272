"""The readable torch reference of ``TopoMap``'s numba kernels (``topo_map_kernels``): same inputs, same outputs.

``TopoMap(backend="torch")`` runs these; ``backend="numba"`` (the default, ~10x faster per env step on the MP3D
graphs) runs the kernels. Both give bit-identical maps (``tests/nav/test_topo_map_backends.py``): the torch ops
here round as the kernels do (``_numba_fma`` makes the kernels' norms torch's fused multiply-add chains), every
min keeps the first minimum, and the reservoir draws are one ``torch.rand`` per candidate slot (merged rows
first, then new ghosts).

Rules (docs/reference.md §3), per candidate slot in order, batched over the maps:

1. the candidate's view is flagged on its node;
2. within ``radius`` of another visited node: an edge to the nearest one (weight = node distance, kept if
   shorter);
3. else within ``radius`` of the nearest alive ghost's mean position: one more observation of that ghost;
4. else a new ghost in the first free slot (none free: ``overflow`` += 1), observed once.

An observation adds to the ghost's running position sum and count, appends (node, view) to its first ``M``
observations, makes the node one of its fronts, and replaces its real position with probability 1 / count.
"""

from __future__ import annotations

import torch

__all__ = ["add_candidates", "floyd_warshall", "ghost_distances", "pair_features"]

INF = float("inf")


def floyd_warshall(w: torch.Tensor, n_used: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """All-pairs shortest paths of K graphs ``w`` [K,N,N] (inf: no edge, 0 diagonal) over their first
    ``n_used`` [K] nodes. Returns (dist [K,N,N], hops [K,N,N]: edges on the chosen path, inf if unreachable).

    Batched pivots: a path through pivot p replaces the current one when shorter by more than 1e-9."""
    N = w.shape[-1]
    d = w.clone()
    hops = torch.where(torch.isfinite(d), (d > 0).float(), torch.full_like(d, INF))
    hops = hops.masked_fill(torch.eye(N, dtype=torch.bool), 0.0)
    used = torch.arange(N)[None] < n_used[:, None]  # [K,N]
    pair_used = used[:, :, None] & used[:, None, :]
    for p in range(N):
        alt = d[:, :, p, None] + d[:, None, p, :]
        better = (alt < d - 1e-9) & pair_used & used[:, p, None, None]
        d = torch.where(better, alt, d)
        hops = torch.where(better, hops[:, :, p, None] + hops[:, None, p, :], hops)
    return d, hops


def ghost_distances(sp: torch.Tensor, fd: torch.Tensor, alive: torch.Tensor
                    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Node→ghost through the best front and ghost→ghost distances.

    ``sp`` [K,Nv,Nv] visited shortest paths, ``fd`` [K,Ng,Nv] ghost→front Euclidean (inf where not a front or
    the ghost is dead), ``alive`` [K,Ng]. Returns ``vg`` [K,Nv,Ng] = min_f sp[v,f] + fd[g,f], ``vg_front``
    [K,Nv,Ng] its first argmin, ``gg`` [K,Ng,Ng] = min_f fd[g1,f] + vg[f,g2] (0 on an alive ghost's diagonal).
    """
    tot = sp[:, :, :, None] + fd.transpose(1, 2)[:, None, :, :]  # [K,v,f,g]
    vg, vg_front = tot.min(2)
    gg = (fd[:, :, :, None] + vg[:, None, :, :]).amin(2)
    gg = gg.masked_fill(torch.eye(fd.shape[1], dtype=torch.bool) & alive[:, :, None], 0.0)
    return vg, vg_front, gg


def pair_features(sp: torch.Tensor, hops: torch.Tensor, vg: torch.Tensor, vg_front: torch.Tensor,
                  gg: torch.Tensor, cur: torch.Tensor, vis_n: torch.Tensor, alive: torch.Tensor, max_dist: float
                  ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The planner's pair distances and the current node's graph distances for K maps.

    Returns ``pair`` [K,N,N] (N = 1 + Nv + Ng; STOP row/col and padding 0) = ``min(d, max_dist) / max_dist``
    with unreachable pairs at 1; ``d_graph`` [K,Nv+Ng] distances from node ``cur`` [K]; ``n_steps`` [K,Nv+Ng]
    nodes on the path (visited: hops + 1; ghost: hops to its best front + 2), inf where unreachable.
    """
    K, Nv, Ng = vg.shape
    bi = torch.arange(K)
    real = torch.cat([torch.arange(Nv)[None] < vis_n[:, None], alive], 1)  # [K,Nv+Ng]
    d = torch.cat([torch.cat([sp, vg], 2), torch.cat([vg.transpose(1, 2), gg], 2)], 1)
    d = torch.where(torch.isfinite(d), d, max_dist).clamp_max(max_dist) / max_dist
    pair = torch.zeros(K, 1 + Nv + Ng, 1 + Nv + Ng)
    pair[:, 1:, 1:] = torch.where(real[:, :, None] & real[:, None, :], d, 0.0)
    hop_c = hops[bi, cur]  # [K,Nv]
    d_graph = torch.cat([sp[bi, cur], vg[bi, cur]], 1)
    n_steps = torch.cat([hop_c + 1, hop_c.gather(1, vg_front[bi, cur]) + 2], 1)
    return pair, d_graph, n_steps


def _observe(m, i, g, node, view, pos, real, u) -> None:
    """One more observation of ghosts ``g`` of maps ``i`` (see the module rules), with reservoir draws ``u``."""
    cnt = m.g_cnt[i, g]
    m.g_sum[i, g] += pos
    m.g_cnt[i, g] = cnt + 1
    keep = cnt < m.M
    if bool(keep.any()):
        m.g_obs[i[keep], g[keep], cnt[keep].long()] = torch.stack([node[keep], view[keep]], -1)
    m.g_front[i, g, node] = True
    take = u * (cnt + 1) < 1.0
    m.g_real[i[take], g[take]] = real[take]


def add_candidates(m, idx: torch.Tensor, node: torch.Tensor, cand_pos: torch.Tensor, cand_view: torch.Tensor,
                   cand_mask: torch.Tensor, cand_real: torch.Tensor, generator: torch.Generator | None) -> None:
    """``TopoMap.add_candidates`` in torch, on the map ``m``'s tensors (see the module rules)."""
    K, C = cand_mask.shape
    ar_v = torch.arange(m.Nv)
    m.view_cand[idx[:, None].expand(K, C)[cand_mask], node[:, None].expand(K, C)[cand_mask],
                cand_view[cand_mask]] = True
    for c in range(C):
        valid = cand_mask[:, c]
        if not bool(valid.any()):
            continue
        i, n, p = idx[valid], node[valid], cand_pos[valid, c]
        real, view = cand_real[valid, c], cand_view[valid, c]
        # rule 2: near another visited node -> an edge
        vmask = (ar_v[None] < m.vis_n[i, None]) & (ar_v[None] != n[:, None])
        dv = torch.where(vmask, (m.vis_pos[i] - p[:, None]).norm(dim=-1), INF)
        dvmin, vj = dv.min(1)
        near_v = dvmin < m.radius
        if bool(near_v.any()):
            ii, nn, jj = i[near_v], n[near_v], vj[near_v]
            w = torch.minimum((m.vis_pos[ii, nn] - m.vis_pos[ii, jj]).norm(dim=-1), m.adj[ii, nn, jj])
            m.adj[ii, nn, jj] = w
            m.adj[ii, jj, nn] = w
        # rule 3: near an alive ghost -> merge
        rest = ~near_v
        dg = torch.where(m.g_alive[i], (m.ghost_pos_of(i) - p[:, None]).norm(dim=-1), INF)
        dgmin, gj = dg.min(1)
        merge = rest & (dgmin < m.radius)
        # rule 4: a new ghost in the first free slot
        new = rest & ~merge
        ni = i[new]
        free = ~m.g_alive[ni]
        has = free.any(1)
        m.overflow.index_add_(0, ni[~has], torch.ones(int((~has).sum()), dtype=torch.long))
        slot = free.float().argmax(1)[has]
        ni = ni[has]
        m.g_alive[ni, slot] = True
        m.g_sum[ni, slot] = 0
        m.g_cnt[ni, slot] = 0
        m.g_obs[ni, slot] = -1
        m.g_front[ni, slot] = False
        # the observations: merged rows first, then the new ghosts (the order of the draws)
        sel = torch.cat([merge.nonzero().squeeze(1), new.nonzero().squeeze(1)[has]])
        if sel.numel():
            u = torch.rand(sel.numel(), generator=generator)
            _observe(m, i[sel], torch.cat([gj[merge], slot]), n[sel], view[sel], p[sel], real[sel], u)
