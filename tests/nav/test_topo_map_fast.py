"""The cropped ``TopoMap.distances`` against the original full-size computation, on random maps (exact)."""

from __future__ import annotations

import pytest
import torch

from etp_rl.nav.topo_map import INF, MAX_DIST, MAX_STEP, TopoMap


def _reference_floyd_warshall(w: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``floyd_warshall`` as first written: batched torch pivots over all N nodes."""
    d = w.clone()
    n = d.shape[-1]
    hops = torch.where(torch.isfinite(d), (d > 0).float(), torch.full_like(d, INF))
    hops = hops.masked_fill(torch.eye(n, dtype=torch.bool), 0.0)
    for k in range(n):
        alt = d[:, :, k, None] + d[:, None, k, :]
        better = alt < d - 1e-9
        d = torch.where(better, alt, d)
        hops = torch.where(better, hops[:, :, k, None] + hops[:, None, k, :], hops)
    return d, hops


def _reference_distances(m: TopoMap, rows: torch.Tensor) -> dict[str, torch.Tensor]:
    """``TopoMap.distances`` as first written in torch (all Nv pivots, full [K,Nv,Nv,Ng] tensors)."""
    sp, hops = _reference_floyd_warshall(m.adj[rows])
    alive = m.g_alive[rows]
    gpos = m.ghost_pos[rows]
    fd = torch.cdist(gpos, m.vis_pos[rows])
    fd = torch.where(m.g_front[rows] & alive[..., None], fd, INF)
    tot = sp[:, :, :, None] + fd.transpose(1, 2)[:, None, :, :]
    vg, vg_front = tot.min(2)
    gg = (fd[:, :, :, None] + vg[:, None, :, :]).amin(2)
    gg = gg.masked_fill(torch.eye(m.Ng, dtype=torch.bool) & alive[:, :, None], 0.0)
    return {"sp": sp, "hops": hops, "front_d": fd, "vg": vg, "vg_front": vg_front, "gg": gg}


def _random_walks(B: int, steps: int, seed: int, Nv: int = 12, Ng: int = 24):
    """B maps grown by a random walk over a coarse lattice (many equal-length paths: ties in every min)."""
    g = torch.Generator().manual_seed(seed)
    m = TopoMap(B, Nv, Ng, 4)
    idx = torch.arange(B)
    pos = torch.zeros(B, 3)
    node = m.add_node(idx, pos, torch.ones(B, dtype=torch.long), torch.full((B,), -1))
    for t in range(steps):
        C = 5
        ang = torch.randint(0, 8, (B, C), generator=g).float() * (torch.pi / 4)
        dist = torch.randint(1, 4, (B, C), generator=g).float() * 0.5 + 0.5
        cpos = pos[:, None] + torch.stack([dist * ang.sin(), torch.zeros(B, C), dist * ang.cos()], -1)
        mask = torch.rand(B, C, generator=g) < 0.8
        m.add_candidates(idx, node, cpos, torch.randint(0, 12, (B, C), generator=g), mask, generator=g)
        yield m, t
        alive = m.g_alive
        if not bool(alive.any(1).all()) or t == steps - 1:
            return
        ghost = torch.multinomial(alive.float(), 1, generator=g).squeeze(1)
        gpos = m.ghost_pos[idx, ghost]
        fd = torch.where(m.g_front[idx, ghost], (m.vis_pos - gpos[:, None]).norm(dim=-1), INF)
        front = fd.argmin(1)
        m.consume(idx, ghost)
        pos = gpos
        node = m.add_node(idx, pos, torch.full((B,), t + 2), front)


def _reference_graph_features(m: TopoMap, cur, rows) -> dict[str, torch.Tensor]:
    """The parts of ``TopoMap.features`` the pair kernel now computes, as first written in torch: ``pair_dist``
    and the graph-distance / path-length columns (5, 6) of ``pos_fts`` (the geometric columns are unchanged
    torch code)."""
    d = _reference_distances(m, rows)
    Nv, Ng = m.Nv, m.Ng
    B = rows.numel()
    bi = torch.arange(B)
    real = torch.cat([torch.arange(Nv)[None] < m.vis_n[rows, None], m.g_alive[rows]], 1)
    hop_c = d["hops"][bi, cur]
    g_hops = torch.gather(hop_c, 1, d["vg_front"][bi, cur]) + 2  # (nodes on the path to the front) + 1
    d_graph = torch.cat([d["sp"][bi, cur], d["vg"][bi, cur]], 1)
    n_steps = torch.cat([hop_c + 1, g_hops], 1)
    fin = lambda x, v: torch.where(torch.isfinite(x), x, v)  # noqa: E731
    cols = torch.stack([fin(d_graph, MAX_DIST) / MAX_DIST, fin(n_steps, MAX_STEP) / MAX_STEP], -1) * real[..., None]
    pd = torch.cat([torch.cat([d["sp"], d["vg"]], 2), torch.cat([d["vg"].transpose(1, 2), d["gg"]], 2)], 1)
    pd = fin(pd, MAX_DIST).clamp_max(MAX_DIST) / MAX_DIST * real[:, :, None] * real[:, None, :]
    pair = torch.zeros(B, 1 + Nv + Ng, 1 + Nv + Ng)
    pair[:, 1:, 1:] = pd
    return {"graph_cols": torch.cat([torch.zeros(B, 1, 2), cols], 1), "pair_dist": pair}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cropped_distances_equal_full(seed: int) -> None:
    checked = 0
    for m, t in _random_walks(B=6, steps=11, seed=seed):
        for rows in (torch.arange(6), torch.tensor([4, 1]), torch.tensor([2])):
            got, want = m.distances(rows), _reference_distances(m, rows)
            for k in want:
                assert torch.equal(got[k], want[k]), (k, t)
            checked += 1
    assert checked >= 9


@pytest.mark.parametrize("seed", [0, 1])
def test_features_equal_reference(seed: int) -> None:
    checked = 0
    for m, t in _random_walks(B=6, steps=11, seed=seed):
        for rows in (torch.arange(6), torch.tensor([4, 1])):
            cur = (m.vis_n[rows] - 1 - (t % 2)).clamp(min=0)
            heading = torch.rand(rows.numel(), generator=torch.Generator().manual_seed(t)) * 6.3
            got, want = m.features(cur, heading, rows=rows), _reference_graph_features(m, cur, rows)
            assert torch.equal(got["pair_dist"], want["pair_dist"]), t
            assert torch.equal(got["pos_fts"][..., 5:], want["graph_cols"]), t
            checked += 1
    assert checked >= 6


def _reference_observe(m: TopoMap, i, g, node, view, pos, real, generator) -> None:
    """``TopoMap._observe`` as first written in torch (before the numba kernels)."""
    cnt = m.g_cnt[i, g]
    m.g_sum[i, g] += pos
    m.g_cnt[i, g] = cnt + 1
    keep = cnt < m.M
    if bool(keep.any()):
        k = cnt[keep].long()
        m.g_obs[i[keep], g[keep], k] = torch.stack([node[keep], view[keep]], -1)
    m.g_front[i, g, node] = True
    u = torch.rand(i.shape[0], generator=generator)
    take = u * (cnt + 1) < 1.0
    m.g_real[i[take], g[take]] = real[take]


def _reference_add_candidates(m: TopoMap, idx, node, cand_pos, cand_view, cand_mask, generator) -> None:
    """``TopoMap.add_candidates`` as first written in torch (one pass per candidate slot for all three rules)."""
    cand_real = cand_pos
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
        vmask = (ar_v[None] < m.vis_n[i, None]) & (ar_v[None] != n[:, None])
        dv = torch.where(vmask, (m.vis_pos[i] - p[:, None]).norm(dim=-1), INF)
        dvmin, vj = dv.min(1)
        near_v = dvmin < m.radius
        if bool(near_v.any()):
            ii, nn, jj = i[near_v], n[near_v], vj[near_v]
            w = (m.vis_pos[ii, nn] - m.vis_pos[ii, jj]).norm(dim=-1)
            w = torch.minimum(w, m.adj[ii, nn, jj])
            m.adj[ii, nn, jj] = w
            m.adj[ii, jj, nn] = w
        rest = ~near_v
        gpos = m.ghost_pos[i]
        dg = torch.where(m.g_alive[i], (gpos - p[:, None]).norm(dim=-1), INF)
        dgmin, gj = dg.min(1)
        merge = rest & (dgmin < m.radius)
        if bool(merge.any()):
            _reference_observe(m, i[merge], gj[merge], n[merge], view[merge], p[merge], real[merge], generator)
        new = rest & ~merge
        if bool(new.any()):
            ii = i[new]
            free = ~m.g_alive[ii]
            has = free.any(1)
            m.overflow[ii[~has]] += 1
            slot = free.float().argmax(1)
            ii, slot = ii[has], slot[has]
            sel = new.nonzero().squeeze(1)[has]
            m.g_alive[ii, slot] = True
            m.g_sum[ii, slot] = 0
            m.g_cnt[ii, slot] = 0
            m.g_obs[ii, slot] = -1
            m.g_front[ii, slot] = False
            _reference_observe(m, ii, slot, n[sel], view[sel], p[sel], real[sel], generator)


_STATE = ("vis_pos", "vis_n", "adj", "view_cand", "g_alive", "g_sum", "g_cnt", "g_real", "g_obs", "g_front",
          "overflow")


@pytest.mark.parametrize("seed,lattice,Ng", [(0, True, 7), (3, True, 7), (1, False, 7), (2, False, 40)])
def test_add_candidates_equals_reference(seed: int, lattice: bool, Ng: int) -> None:
    """Same map state and the same generator stream as the per-slot torch original: on a lattice (exact ties in
    every min, ghost overflow with Ng small) and at continuous positions (distances near the merge radius)."""
    g = torch.Generator().manual_seed(seed)
    B, Nv = 5, 10
    maps = [TopoMap(B, Nv, Ng, 3), TopoMap(B, Nv, Ng, 3)]
    gens = [torch.Generator().manual_seed(seed + 100), torch.Generator().manual_seed(seed + 100)]
    idx = torch.arange(B)
    pos = torch.zeros(B, 3)
    node = [m.add_node(idx, pos, torch.ones(B, dtype=torch.long), torch.full((B,), -1)) for m in maps][0]
    for t in range(8):
        C = 6
        ang = torch.randint(0, 8, (B, C), generator=g).float() * (torch.pi / 4)
        dist = torch.randint(0, 5, (B, C), generator=g).float() * 0.4 + 0.2
        if not lattice:
            ang = ang + torch.rand(B, C, generator=g) * 0.3
            dist = dist + torch.rand(B, C, generator=g) * 0.45
        cpos = pos[:, None] + torch.stack([dist * ang.sin(), torch.zeros(B, C), dist * ang.cos()], -1)
        view = torch.randint(0, 12, (B, C), generator=g)
        mask = torch.rand(B, C, generator=g) < 0.85
        maps[0].add_candidates(idx, node, cpos, view, mask, generator=gens[0])
        _reference_add_candidates(maps[1], idx, node, cpos, view, mask, gens[1])
        for k in _STATE:
            assert torch.equal(getattr(maps[0], k), getattr(maps[1], k)), (k, t)
        assert torch.equal(torch.rand(3, generator=gens[0]), torch.rand(3, generator=gens[1]))
        alive = maps[0].g_alive
        if not bool(alive.any(1).all()) or t == 7:
            break
        ghost = torch.multinomial(alive.float(), 1, generator=g).squeeze(1)
        gpos = maps[0].ghost_pos[idx, ghost]
        front = torch.where(maps[0].g_front[idx, ghost], (maps[0].vis_pos - gpos[:, None]).norm(dim=-1), INF).argmin(1)
        for m in maps:
            m.consume(idx, ghost)
        pos = gpos
        node = [m.add_node(idx, pos, torch.full((B,), t + 2), front) for m in maps][0]
    if Ng < 10:
        assert int(maps[0].overflow.sum()) > 0  # the overflow path was exercised


if __name__ == "__main__":
    pytest.main([__file__])
