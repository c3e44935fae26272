"""Batched topological map: visited nodes, ghost nodes, graph distances and planner features (spec §3).

All state is padded tensors over B maps: ``Nv`` visited slots (creation order) and ``Ng`` ghost slots. Per step:
the current pose becomes a new visited node joined to its *front* node (the node the chosen ghost was
approached from); each candidate within ``merge_radius_m`` (3-D Euclidean) of a visited node adds an edge to
it; else within ``merge_radius_m`` of an alive ghost's mean position it merges (position running mean, one more
(node, view) observation, the node becomes one of the ghost's fronts); else it opens a new ghost. A chosen
ghost is consumed. Graph distances are all-pairs shortest paths over visited nodes (batched Floyd–Warshall);
a ghost is reached through its best front: d(v, g) = min_f sp(v, f) + |f − g|.

The only Python loops are over the ≤ 5 candidates of a step and the Nv pivots of Floyd–Warshall (batched
over B); none run over nodes of a map.
"""

from __future__ import annotations

import math

import torch

__all__ = ["TopoMap", "floyd_warshall", "MAX_DIST", "MAX_STEP"]

MAX_DIST = 30.0  # m, distance scale of pos_fts / pair_dist (spec §3)
MAX_STEP = 10.0  # hop scale of pos_fts
INF = float("inf")


def floyd_warshall(w: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """All-pairs shortest paths of a batch of small graphs.

    Args:
        w: [B,N,N] edge weights, inf = no edge, 0 on the diagonal.

    Returns:
        (dist [B,N,N], hops [B,N,N] number of edges on the chosen shortest path; inf where unreachable).
    """
    d = w.clone()
    n = d.shape[-1]
    hops = torch.where(torch.isfinite(d), (d > 0).float(), torch.full_like(d, INF))
    eye = torch.eye(n, dtype=torch.bool, device=w.device)
    hops = hops.masked_fill(eye, 0.0)
    for k in range(n):  # pivots, batched over B
        alt = d[:, :, k, None] + d[:, None, k, :]
        better = alt < d - 1e-9
        d = torch.where(better, alt, d)
        hops = torch.where(better, hops[:, :, k, None] + hops[:, None, k, :], hops)
    return d, hops


class TopoMap:
    """B topological maps as padded tensors.

    Args:
        batch_size: B.
        max_visited: Nv visited slots (must cover the step limit).
        max_ghosts: Ng ghost slots (consumed slots are reused).
        max_ghost_obs: M (node, view) observations kept per ghost (the running mean uses all of them).
        merge_radius_m: 0.5 m (reference ``loc_noise``).
    """

    def __init__(
        self, batch_size: int, max_visited: int, max_ghosts: int, max_ghost_obs: int, merge_radius_m: float = 0.5
    ) -> None:
        B, Nv, Ng, M = batch_size, max_visited, max_ghosts, max_ghost_obs
        self.B, self.Nv, self.Ng, self.M, self.radius = B, Nv, Ng, M, merge_radius_m
        self.vis_pos = torch.zeros(B, Nv, 3)
        self.vis_n = torch.zeros(B, dtype=torch.long)
        self.vis_step = torch.zeros(B, Nv, dtype=torch.long)
        self.stop_score = torch.full((B, Nv), -INF)  # saved STOP score per visited node (stop rule)
        self.adj = torch.full((B, Nv, Nv), INF)
        self.view_cand = torch.zeros(B, Nv, 12, dtype=torch.bool)
        self.g_alive = torch.zeros(B, Ng, dtype=torch.bool)
        self.g_sum = torch.zeros(B, Ng, 3)
        self.g_cnt = torch.zeros(B, Ng)
        self.g_real = torch.zeros(B, Ng, 3)  # one observed "real" position per ghost, uniformly sampled
        self.g_obs = torch.full((B, Ng, M, 2), -1, dtype=torch.long)
        self.g_front = torch.zeros(B, Ng, Nv, dtype=torch.bool)
        self.overflow = torch.zeros(B, dtype=torch.long)  # candidates dropped for lack of a ghost slot
        self._eye = torch.eye(Nv, dtype=torch.bool)
        self.reset(torch.ones(B, dtype=torch.bool))

    # ------------------------------------------------------------------------------------------------ state
    def reset(self, rows: torch.Tensor) -> None:
        """Clear the maps of ``rows`` ([B] bool)."""
        r = rows
        self.vis_pos[r] = 0
        self.vis_n[r] = 0
        self.vis_step[r] = 0
        self.stop_score[r] = -INF
        self.adj[r] = torch.where(self._eye, 0.0, INF)
        self.view_cand[r] = False
        self.g_alive[r] = False
        self.g_sum[r] = 0
        self.g_cnt[r] = 0
        self.g_real[r] = 0
        self.g_obs[r] = -1
        self.g_front[r] = False
        self.overflow[r] = 0

    @property
    def ghost_pos(self) -> torch.Tensor:
        """[B,Ng,3] mean position of every ghost slot (0 for dead slots)."""
        return self.ghost_pos_of(slice(None))

    def ghost_pos_of(self, rows) -> torch.Tensor:
        """``ghost_pos`` of maps ``rows`` only ([K,Ng,3]; computes nothing for the other maps)."""
        return self.g_sum[rows] / self.g_cnt[rows].clamp_min(1)[..., None]

    def add_node(self, idx: torch.Tensor, pos: torch.Tensor, step: torch.Tensor, front: torch.Tensor) -> torch.Tensor:
        """Append a visited node at ``pos`` [K,3] for maps ``idx`` [K], joined to ``front`` [K] (−1: none).

        Returns the new node's slot [K]. Raises if a map is full (the env sizes Nv to the step limit).
        """
        slot = self.vis_n[idx]
        if bool((slot >= self.Nv).any()):
            raise RuntimeError(f"TopoMap: more than max_visited={self.Nv} visited nodes; raise max_visited")
        self.vis_pos[idx, slot] = pos
        self.vis_step[idx, slot] = step
        self.vis_n[idx] = slot + 1
        has = front >= 0
        if bool(has.any()):
            i, s, f = idx[has], slot[has], front[has]
            w = (self.vis_pos[i, f] - pos[has]).norm(dim=-1)
            self.adj[i, s, f] = w
            self.adj[i, f, s] = w
        return slot

    def add_candidates(
        self,
        idx: torch.Tensor,
        node: torch.Tensor,
        cand_pos: torch.Tensor,
        cand_view: torch.Tensor,
        cand_mask: torch.Tensor,
        cand_real: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> None:
        """Add the candidates seen from visited ``node`` [K] of maps ``idx`` [K].

        ``cand_pos`` [K,C,3] estimated positions, ``cand_view`` [K,C], ``cand_mask`` [K,C]; ``cand_real`` [K,C,3]
        collision-aware positions used by the expert (defaults to ``cand_pos``). Candidates are handled in slot
        order, as the reference does, so two close candidates of one step merge into one ghost.
        """
        if cand_real is None:
            cand_real = cand_pos
        K, C = cand_mask.shape
        ar_v = torch.arange(self.Nv)
        self.view_cand[idx[:, None].expand(K, C)[cand_mask], node[:, None].expand(K, C)[cand_mask],
                       cand_view[cand_mask]] = True
        # 1) near a visited node (other than the current one) -> edge, no ghost. Visited nodes do not change
        # while candidates are added, so this test runs for all candidates at once; an edge's weight is the
        # distance between its two nodes, so repeated pairs write the same value.
        vmask = (ar_v[None] < self.vis_n[idx, None]) & (ar_v[None] != node[:, None])  # [K,Nv]
        dv = torch.where(vmask[:, None], (self.vis_pos[idx][:, None] - cand_pos[:, :, None]).norm(dim=-1), INF)
        dvmin, vj = dv.min(2)  # [K,C]
        near_v = cand_mask & (dvmin < self.radius)
        if bool(near_v.any()):
            kk, cc = near_v.nonzero(as_tuple=True)
            ii, nn, jj = idx[kk], node[kk], vj[kk, cc]
            w = (self.vis_pos[ii, nn] - self.vis_pos[ii, jj]).norm(dim=-1)
            w = torch.minimum(w, self.adj[ii, nn, jj])
            self.adj[ii, nn, jj] = w
            self.adj[ii, jj, nn] = w
        rest_all = cand_mask & ~near_v
        for c in range(C):  # candidates in slot order, batched over K (ghosts change from one to the next; the
            # reservoir draws of one slot are taken together, so the slots cannot be packed per map)
            rest = rest_all[:, c]
            if not bool(rest.any()):
                continue
            i, n, p = idx[rest], node[rest], cand_pos[rest, c]
            real, view = cand_real[rest, c], cand_view[rest, c]
            # 2) near an alive ghost -> merge
            gpos = self.ghost_pos_of(i)
            dg = torch.where(self.g_alive[i], (gpos - p[:, None]).norm(dim=-1), INF)
            dgmin, gj = dg.min(1)
            merge = dgmin < self.radius
            # 3) otherwise a new ghost in the first free slot
            new = ~merge
            sel_m = merge.nonzero().squeeze(1)
            sel_n = new.nonzero().squeeze(1)
            if sel_n.numel():
                ii = i[sel_n]
                free = ~self.g_alive[ii]
                has = free.any(1)
                if not bool(has.all()):
                    self.overflow[ii[~has]] += 1
                slot = free.float().argmax(1)
                ii, slot, sel_n = ii[has], slot[has], sel_n[has]
                self.g_alive[ii, slot] = True
                self.g_sum[ii, slot] = 0
                self.g_cnt[ii, slot] = 0
                self.g_obs[ii, slot] = -1
                self.g_front[ii, slot] = False
                gj = gj.clone()
                gj[sel_n] = slot
            # one observation call, merged rows first (the order of the reservoir draws)
            sel = torch.cat([sel_m, sel_n])
            if sel.numel():
                self._observe(i[sel], gj[sel], n[sel], view[sel], p[sel], real[sel], generator)

    def _observe(self, i, g, node, view, pos, real, generator) -> None:
        """One more observation of ghosts ``g`` of maps ``i``: running mean, obs list, fronts, real position."""
        cnt = self.g_cnt[i, g]
        self.g_sum[i, g] += pos
        self.g_cnt[i, g] = cnt + 1
        keep = cnt < self.M
        if bool(keep.any()):
            k = cnt[keep].long()
            self.g_obs[i[keep], g[keep], k] = torch.stack([node[keep], view[keep]], -1)
        self.g_front[i, g, node] = True
        # reservoir sampling: the stored real position is uniform over all observations (reference: random pick)
        u = torch.rand(i.shape[0], generator=generator)
        take = u * (cnt + 1) < 1.0
        self.g_real[i[take], g[take]] = real[take]

    def consume(self, idx: torch.Tensor, ghost: torch.Tensor) -> None:
        """Delete ghost slots ``ghost`` [K] of maps ``idx`` [K] (``consume_ghost``)."""
        self.g_alive[idx, ghost] = False
        self.g_front[idx, ghost] = False
        self.g_obs[idx, ghost] = -1
        self.g_sum[idx, ghost] = 0
        self.g_cnt[idx, ghost] = 0

    # -------------------------------------------------------------------------------------------- distances
    def distances(self, rows: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Graph distances of the maps ``rows`` [K] (all B if None).

        Returns:
            ``sp`` [K,Nv,Nv] visited shortest paths, ``hops`` [K,Nv,Nv] edges on them, ``front_d`` [K,Ng,Nv]
            Euclidean ghost→front (inf if not a front), ``vg`` [K,Nv,Ng] node→ghost, ``vg_front`` [K,Nv,Ng]
            the best front, ``gg`` [K,Ng,Ng] ghost→ghost.
        """
        r = slice(None) if rows is None else rows
        adj, alive = self.adj[r], self.g_alive[r]
        K, Nv, Ng = adj.shape[0], self.Nv, self.Ng
        # Work on the occupied corner only: n visited slots (the most any of these maps has) and G ghost slots (up
        # to the last alive one). Slots past them have no edge and no front, so every min over them is inf and
        # the full-size results are exactly the padding written below (sp/hops inf off the diagonal, vg/gg inf,
        # vg_front 0); tests/nav/test_topo_map.py checks this against the uncropped computation.
        n = max(int(self.vis_n[r].max()) if K else 1, 1)
        ar_g = torch.arange(1, Ng + 1)
        G = max(int((alive * ar_g).amax()) if K else 1, 1)
        sp_n, hops_n = floyd_warshall(adj[:, :n, :n])
        eye_v = self._eye
        sp = torch.where(eye_v, 0.0, INF).expand(K, Nv, Nv).clone()
        hops = sp.clone()
        sp[:, :n, :n] = sp_n
        hops[:, :n, :n] = hops_n
        gpos = self.ghost_pos_of(r)
        fd = torch.cdist(gpos, self.vis_pos[r])  # [K,Ng,Nv] (full size: cdist's algorithm depends on the size)
        fd = torch.where(self.g_front[r] & alive[..., None], fd, INF)
        fd_n = fd[:, :G, :n]
        # node -> ghost through its best front: min_f sp[v,f] + |f - g|
        tot = sp_n[:, :, :, None] + fd_n.transpose(1, 2)[:, None, :, :]  # [K,n(v),n(f),G]
        vg_n, vgf_n = tot.min(2)
        vg = torch.full((K, Nv, Ng), INF)
        vg_front = torch.zeros(K, Nv, Ng, dtype=torch.long)
        vg[:, :n, :G] = vg_n
        vg_front[:, :n, :G] = vgf_n
        # ghost -> ghost: min_f1 |g1 - f1| + d(f1, g2)
        gg = torch.full((K, Ng, Ng), INF)
        gg[:, :G, :G] = (fd_n[:, :, :, None] + vg_n[:, None, :, :]).amin(2)  # [K,G,G]
        eye = torch.eye(self.Ng, dtype=torch.bool)
        gg = gg.masked_fill(eye & alive[:, :, None], 0.0)
        return {"sp": sp, "hops": hops, "front_d": fd, "vg": vg, "vg_front": vg_front, "gg": gg}

    # -------------------------------------------------------------------------------------------- features
    def features(self, cur: torch.Tensor, heading: torch.Tensor, dist: dict[str, torch.Tensor] | None = None,
                 rows: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Planner inputs of maps ``rows`` [K] (all B if None), relative to their current node ``cur`` [K] and
        agent ``heading`` [K] (yaw); ``dist`` = ``self.distances(rows)`` if already computed.

        Returns ``pos_fts`` [K,N,7], ``pair_dist`` [K,N,N], ``step_ids`` [K,N], ``node_mask`` [K,N],
        ``ghost_mask`` [K,Ng], with N = 1 + Nv + Ng (STOP, visited slots, ghost slots).
        """
        r = slice(None) if rows is None else rows
        d = self.distances(rows) if dist is None else dist
        Nv, Ng = self.Nv, self.Ng
        vis_pos, vis_n = self.vis_pos[r], self.vis_n[r]
        B = vis_pos.shape[0]
        bi = torch.arange(B)
        vis_real = torch.arange(Nv)[None] < vis_n[:, None]
        g_real = self.g_alive[r]
        pos = torch.cat([vis_pos, self.ghost_pos_of(r)], 1)  # [K,Nv+Ng,3]
        cpos = vis_pos[bi, cur]  # [K,3]
        delta = pos - cpos[:, None]
        dxz = delta[..., [0, 2]].norm(dim=-1)
        dn = delta.norm(dim=-1)
        yaw_t = torch.atan2(-delta[..., 0], -delta[..., 2])
        rel_ccw = torch.remainder(yaw_t - heading[:, None], 2 * math.pi)
        h = torch.where(dxz > 1e-6, torch.remainder(2 * math.pi - rel_ccw, 2 * math.pi), 0.0)  # clockwise
        # deviation: true elevation from the y (up) axis; the reference's arcsin(dz/|d|) is a frame quirk (spec §3)
        e = torch.where(dn > 1e-6, torch.asin((delta[..., 1] / dn.clamp_min(1e-6)).clamp(-1, 1)), 0.0)
        sp_c = d["sp"][bi, cur]  # [B,Nv]
        hop_c = d["hops"][bi, cur]
        g_graph = d["vg"][bi, cur]  # [B,Ng]
        f_best = d["vg_front"][bi, cur]  # [B,Ng]
        g_hops = torch.gather(hop_c, 1, f_best) + 2  # (nodes on the path to the front) + 1
        d_graph = torch.cat([sp_c, g_graph], 1)
        n_steps = torch.cat([hop_c + 1, g_hops], 1)
        real = torch.cat([vis_real, g_real], 1)
        fin = lambda x, v: torch.where(torch.isfinite(x), x, v)  # noqa: E731
        fts = torch.stack([h.sin(), h.cos(), e.sin(), e.cos(), dn / MAX_DIST, fin(d_graph, MAX_DIST) / MAX_DIST,
                           fin(n_steps, MAX_STEP) / MAX_STEP], -1) * real[..., None]
        pos_fts = torch.cat([torch.zeros(B, 1, 7), fts], 1)
        # pair distances [N,N]: visited-visited sp, visited-ghost vg, ghost-ghost gg; STOP row/col and padding 0
        top = torch.cat([d["sp"], d["vg"]], 2)
        bot = torch.cat([d["vg"].transpose(1, 2), d["gg"]], 2)
        pd = torch.cat([top, bot], 1)
        pd = fin(pd, MAX_DIST).clamp_max(MAX_DIST) / MAX_DIST
        pd = pd * real[:, :, None] * real[:, None, :]
        pair = torch.zeros(B, 1 + Nv + Ng, 1 + Nv + Ng)
        pair[:, 1:, 1:] = pd
        step_ids = torch.cat([torch.zeros(B, 1, dtype=torch.long), self.vis_step[r] * vis_real,
                              torch.zeros(B, Ng, dtype=torch.long)], 1)
        node_mask = torch.cat([torch.ones(B, 1, dtype=torch.bool), real], 1)
        return {"pos_fts": pos_fts, "pair_dist": pair, "step_ids": step_ids, "node_mask": node_mask,
                "ghost_mask": g_real.clone()}
