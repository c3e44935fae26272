"""Batched topological map: visited nodes, ghost nodes, graph distances and planner features (docs/reference.md §3).

All state is padded tensors over B maps: ``Nv`` visited slots (creation order) and ``Ng`` ghost slots. Per step:
the current pose becomes a new visited node joined to its *front* node (the node the chosen ghost was
approached from); each candidate within ``merge_radius_m`` (3-D Euclidean) of a visited node adds an edge to
it; else within ``merge_radius_m`` of an alive ghost's mean position it merges (position running mean, one more
(node, view) observation, the node becomes one of the ghost's fronts); else it opens a new ghost. A chosen
ghost is consumed. Graph distances are all-pairs shortest paths over visited nodes (batched Floyd–Warshall);
a ghost is reached through its best front: d(v, g) = min_f sp(v, f) + |f − g|.

The merge rules, Floyd–Warshall, the node/ghost distances and the pair features have two implementations,
chosen by ``backend``: ``"torch"``, the readable reference (``topo_map_torch``), and ``"numba"`` (default), the
kernels of ``topo_map_kernels``, in place on this map's arrays (the only Python loop there is over the candidate
slots of a step: one pair of kernel calls each, batched over the maps, with that slot's reservoir draws between
them). Both give the same maps, bit for bit (``tests/nav/test_topo_map_backends.py``).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from etp_rl.nav import topo_map_kernels as K_
from etp_rl.nav import topo_map_torch as T_

__all__ = ["MAP_BACKENDS", "TopoMap", "floyd_warshall", "MAX_DIST", "MAX_STEP"]

MAP_BACKENDS = ("numba", "torch")


def _np(t: torch.Tensor, dtype) -> np.ndarray:
    """A contiguous numpy array of ``t`` (a view when it already is one of ``dtype``) for the kernels."""
    return np.ascontiguousarray(t.detach().numpy(), dtype=dtype)


MAX_DIST = 30.0  # m, distance scale of pos_fts / pair_dist (docs/reference.md §3)
MAX_STEP = 10.0  # hop scale of pos_fts
INF = float("inf")


def floyd_warshall(w: torch.Tensor, n_used: torch.Tensor | None = None, backend: str = "numba"
                   ) -> tuple[torch.Tensor, torch.Tensor]:
    """All-pairs shortest paths of a batch of small graphs (numba: one kernel call; torch: batched pivots).

    Args:
        w: [B,N,N] float32 edge weights, inf = no edge, 0 on the diagonal.
        n_used: [B] number of leading nodes that can have edges (default N); the rest are skipped.
        backend: ``"numba"`` or ``"torch"`` (the same result).

    Returns:
        (dist [B,N,N], hops [B,N,N] number of edges on the chosen shortest path; inf where unreachable).
    """
    B, N = w.shape[0], w.shape[-1]
    n_used = torch.full((B,), N) if n_used is None else n_used
    if backend == "torch":
        return T_.floyd_warshall(w, n_used)
    d, hops = torch.empty(B, N, N), torch.empty(B, N, N)
    K_.floyd_warshall_into(_np(w, np.float32), _np(n_used, np.int64), d.numpy(), hops.numpy())
    return d, hops


class TopoMap:
    """B topological maps as padded tensors.

    Args:
        batch_size: B.
        max_visited: Nv visited slots (must cover the step limit).
        max_ghosts: Ng ghost slots (consumed slots are reused).
        max_ghost_obs: M (node, view) observations kept per ghost (the running mean uses all of them).
        merge_radius_m: 0.5 m (reference ``loc_noise``).
        backend: ``"numba"`` (kernels, default) or ``"torch"`` (the readable reference); the same maps.
    """

    def __init__(
        self, batch_size: int, max_visited: int, max_ghosts: int, max_ghost_obs: int, merge_radius_m: float = 0.5,
        backend: str = "numba",
    ) -> None:
        if backend not in MAP_BACKENDS:
            raise ValueError(f"TopoMap backend={backend!r}; known: {list(MAP_BACKENDS)}")
        self.backend = backend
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
        if self.backend == "torch":
            T_.add_candidates(self, idx, node, cand_pos, cand_view, cand_mask, cand_real, generator)
            return
        K, C = cand_mask.shape
        idx_n, node_n = _np(idx, np.int64), _np(node, np.int64)
        pos_n, real_n = _np(cand_pos, np.float32), _np(cand_real, np.float32)
        view_n, mask_n = _np(cand_view, np.int64), _np(cand_mask, np.bool_)
        radius = np.float32(self.radius)
        rest = np.empty((K, C), np.bool_)
        K_.mark_and_link(self.view_cand.numpy(), self.adj.numpy(), self.vis_pos.numpy(), self.vis_n.numpy(),
                         idx_n, node_n, pos_n, view_n, mask_n, radius, rest)
        # candidates in slot order, batched over K: ghosts change from one slot to the next, and the reservoir
        # draws of one slot are one torch.rand call between the two kernels
        sel_k, sel_g = np.empty(K, np.int64), np.empty(K, np.int64)
        g_alive, g_sum, g_cnt, g_obs = self.g_alive.numpy(), self.g_sum.numpy(), self.g_cnt.numpy(), self.g_obs.numpy()
        g_front, g_real = self.g_front.numpy(), self.g_real.numpy()
        for c in np.flatnonzero(rest.any(0)).tolist():
            n_sel = K_.slot_decide(c, rest, idx_n, pos_n, g_alive, g_sum, g_cnt, g_obs, g_front,
                                   self.overflow.numpy(), radius, sel_k, sel_g)
            if n_sel:
                u = torch.rand(n_sel, generator=generator).numpy()
                K_.slot_observe(c, n_sel, sel_k, sel_g, u, idx_n, node_n, pos_n, real_n, view_n, g_sum, g_cnt,
                                g_obs, g_front, g_real)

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
        alive, n_used = self.g_alive[r], self.vis_n[r]
        sp, hops = floyd_warshall(self.adj[r], n_used, self.backend)
        fd = torch.cdist(self.ghost_pos_of(r), self.vis_pos[r])  # [K,Ng,Nv] (cdist's own algorithm for this size)
        fd = torch.where(self.g_front[r] & alive[..., None], fd, INF)
        if self.backend == "torch":
            vg, vg_front, gg = T_.ghost_distances(sp, fd, alive)
            return {"sp": sp, "hops": hops, "front_d": fd, "vg": vg, "vg_front": vg_front, "gg": gg}
        K, Nv, Ng = sp.shape[0], self.Nv, self.Ng
        vg, vg_front, gg = torch.empty(K, Nv, Ng), torch.empty(K, Nv, Ng, dtype=torch.long), torch.empty(K, Ng, Ng)
        K_.ghost_distances_into(sp.numpy(), fd.numpy(), alive.numpy(), n_used.numpy(), vg.numpy(), vg_front.numpy(),
                                gg.numpy())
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
        # deviation: true elevation from the y (up) axis; the reference's arcsin(dz/|d|) is a frame quirk (docs/reference.md §3)
        e = torch.where(dn > 1e-6, torch.asin((delta[..., 1] / dn.clamp_min(1e-6)).clamp(-1, 1)), 0.0)
        # pair distances [N,N] (visited-visited sp, visited-ghost vg, ghost-ghost gg; STOP row/col and padding 0)
        # and the current node's graph distance / path length to every node, in one kernel call
        N = 1 + Nv + Ng
        if self.backend == "torch":
            pair, d_graph, n_steps = T_.pair_features(d["sp"], d["hops"], d["vg"], d["vg_front"], d["gg"], cur, vis_n,
                                                      g_real, MAX_DIST)
        else:
            pair, d_graph, n_steps = torch.empty(B, N, N), torch.empty(B, Nv + Ng), torch.empty(B, Nv + Ng)
            K_.pair_features_into(d["sp"].numpy(), d["hops"].numpy(), d["vg"].numpy(), d["vg_front"].numpy(),
                                  d["gg"].numpy(), _np(cur, np.int64), _np(vis_n, np.int64), _np(g_real, np.bool_),
                                  np.float32(MAX_DIST), pair.numpy(), d_graph.numpy(), n_steps.numpy())
        real = torch.cat([vis_real, g_real], 1)
        fin = lambda x, v: torch.where(torch.isfinite(x), x, v)  # noqa: E731
        fts = torch.stack([h.sin(), h.cos(), e.sin(), e.cos(), dn / MAX_DIST, fin(d_graph, MAX_DIST) / MAX_DIST,
                           fin(n_steps, MAX_STEP) / MAX_STEP], -1) * real[..., None]
        pos_fts = torch.cat([torch.zeros(B, 1, 7), fts], 1)
        step_ids = torch.cat([torch.zeros(B, 1, dtype=torch.long), self.vis_step[r] * vis_real,
                              torch.zeros(B, Ng, dtype=torch.long)], 1)
        node_mask = torch.cat([torch.ones(B, 1, dtype=torch.bool), real], 1)
        return {"pos_fts": pos_fts, "pair_dist": pair, "step_ids": step_ids, "node_mask": node_mask,
                "ghost_mask": g_real.clone()}
