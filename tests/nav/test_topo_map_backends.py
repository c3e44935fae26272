"""``TopoMap(backend="numba")`` (the kernels) against ``backend="torch"`` (the readable reference,
``nav/topo_map_torch.py``): the same map state, distances, features and generator stream, bit for bit
(tolerance 0: ``torch.equal``), on random maps with exact ties (lattices), near-radius distances and ghost
overflow."""

from __future__ import annotations

import pytest
import torch

from etp_rl.nav.topo_map import INF, TopoMap, floyd_warshall

_STATE = ("vis_pos", "vis_n", "vis_step", "adj", "view_cand", "g_alive", "g_sum", "g_cnt", "g_real", "g_obs",
          "g_front", "overflow")


def _assert_same_maps(a: TopoMap, b: TopoMap, what) -> None:
    for k in _STATE:
        assert torch.equal(getattr(a, k), getattr(b, k)), (k, what)


def _random_walks(B: int, steps: int, seed: int, *, Nv: int = 12, Ng: int = 24, C: int = 5, lattice: bool = True,
                  M: int = 4):
    """Two maps, numba and torch, grown by the same random walk (each with its own, equally seeded generator for
    the reservoir draws). On a lattice many paths have equal lengths (ties in every min)."""
    g = torch.Generator().manual_seed(seed)
    maps = [TopoMap(B, Nv, Ng, M, backend="numba"), TopoMap(B, Nv, Ng, M, backend="torch")]
    gens = [torch.Generator().manual_seed(seed + 100) for _ in maps]
    idx = torch.arange(B)
    pos = torch.zeros(B, 3)
    node = [m.add_node(idx, pos, torch.ones(B, dtype=torch.long), torch.full((B,), -1)) for m in maps][0]
    for t in range(steps):
        ang = torch.randint(0, 8, (B, C), generator=g).float() * (torch.pi / 4)
        dist = torch.randint(0, 5, (B, C), generator=g).float() * 0.4 + 0.2
        if not lattice:
            ang = ang + torch.rand(B, C, generator=g) * 0.3
            dist = dist + torch.rand(B, C, generator=g) * 0.45
        cpos = pos[:, None] + torch.stack([dist * ang.sin(), torch.zeros(B, C), dist * ang.cos()], -1)
        view = torch.randint(0, 12, (B, C), generator=g)
        mask = torch.rand(B, C, generator=g) < 0.85
        for m, gen in zip(maps, gens, strict=True):
            m.add_candidates(idx, node, cpos, view, mask, generator=gen)
        _assert_same_maps(*maps, t)
        assert torch.equal(gens[0].get_state(), gens[1].get_state()), t  # the same draws
        yield maps, t
        alive = maps[0].g_alive
        if not bool(alive.any(1).all()) or t == steps - 1:
            return
        ghost = torch.multinomial(alive.float(), 1, generator=g).squeeze(1)
        gpos = maps[0].ghost_pos[idx, ghost]
        front = torch.where(maps[0].g_front[idx, ghost], (maps[0].vis_pos - gpos[:, None]).norm(dim=-1),
                            INF).argmin(1)
        for m in maps:
            m.consume(idx, ghost)
        pos = gpos
        node = [m.add_node(idx, pos, torch.full((B,), t + 2), front) for m in maps][0]


@pytest.mark.parametrize("seed,lattice,Ng", [(0, True, 7), (3, True, 7), (1, False, 7), (2, False, 40)])
def test_add_candidates_backends_equal(seed: int, lattice: bool, Ng: int) -> None:
    """Merge rules: on a lattice (exact ties, overflow with Ng small) and at continuous positions (distances near
    the merge radius)."""
    maps = None
    for maps, _ in _random_walks(B=5, steps=8, seed=seed, Nv=10, Ng=Ng, C=6, lattice=lattice, M=3):
        pass
    if Ng < 10:
        assert int(maps[0].overflow.sum()) > 0  # the overflow path was exercised


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_distances_and_features_backends_equal(seed: int) -> None:
    checked = 0
    for (a, b), t in _random_walks(B=6, steps=11, seed=seed):
        for rows in (None, torch.tensor([4, 1]), torch.tensor([2])):
            da, db = a.distances(rows), b.distances(rows)
            for k in da:
                assert torch.equal(da[k], db[k]), (k, t)
            K = 6 if rows is None else rows.numel()
            vis_n = a.vis_n if rows is None else a.vis_n[rows]
            cur = (vis_n - 1 - (t % 2)).clamp(min=0)
            heading = torch.rand(K, generator=torch.Generator().manual_seed(t)) * 6.3
            fa, fb = a.features(cur, heading, rows=rows), b.features(cur, heading, rows=rows)
            for k in fa:
                assert torch.equal(fa[k], fb[k]), (k, t)
            checked += 1
    assert checked >= 9


def test_floyd_warshall_backends_equal_and_known_answer() -> None:
    """Random sparse graphs (some unreachable pairs, nodes past ``n_used`` skipped), and a path graph whose
    distances and hop counts are known."""
    g = torch.Generator().manual_seed(0)
    K, N = 8, 9
    w = torch.where(torch.rand(K, N, N, generator=g) < 0.3, torch.rand(K, N, N, generator=g) * 3, INF)
    w = torch.minimum(w, w.transpose(1, 2)).masked_fill(torch.eye(N, dtype=torch.bool), 0.0)
    n_used = torch.randint(1, N + 1, (K,), generator=g)
    for a, b in zip(floyd_warshall(w, n_used, "numba"), floyd_warshall(w, n_used, "torch"), strict=True):
        assert torch.equal(a, b)
    path = torch.full((1, 4, 4), INF).masked_fill(torch.eye(4, dtype=torch.bool), 0.0)
    for i in range(3):
        path[0, i, i + 1] = path[0, i + 1, i] = 1.0 + i
    for backend in ("numba", "torch"):
        d, hops = floyd_warshall(path, backend=backend)
        assert d[0, 0].tolist() == [0.0, 1.0, 3.0, 6.0] and hops[0, 0].tolist() == [0.0, 1.0, 2.0, 3.0]


def test_unknown_backend_is_an_error() -> None:
    with pytest.raises(ValueError, match="backend='cuda'"):
        TopoMap(1, 4, 4, 2, backend="cuda")


if __name__ == "__main__":
    pytest.main([__file__])
