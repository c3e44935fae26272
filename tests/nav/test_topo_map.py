from __future__ import annotations

import math

import networkx as nx
import pytest
import torch

from etp_rl.nav.topo_map import MAX_DIST, TopoMap, floyd_warshall


def _map(B=1, Nv=6, Ng=8, M=3):
    return TopoMap(B, Nv, Ng, M)


def _node(m, pos, step, front=-1, b=0):
    return m.add_node(torch.tensor([b]), torch.tensor([pos], dtype=torch.float32), torch.tensor([step]),
                      torch.tensor([front]))


def _cands(m, node, pts, views=None, b=0):
    C = len(pts)
    m.add_candidates(torch.tensor([b]), node, torch.tensor([pts], dtype=torch.float32),
                     torch.tensor([views or list(range(C))]), torch.ones(1, C, dtype=torch.bool))


def test_merge_running_mean_obs_and_fronts():
    m = _map()
    n0 = _node(m, (0, 0, 0), 1)
    _cands(m, n0, [(0, 0, -2.0), (0, 0, -2.3), (3, 0, 0)], views=[0, 1, 9])  # first two merge (0.3 m)
    assert m.g_alive[0].sum() == 2
    assert torch.allclose(m.ghost_pos[0, 0], torch.tensor([0, 0, -2.15]))
    assert m.g_cnt[0, 0] == 2 and m.g_obs[0, 0, :2].tolist() == [[0, 0], [0, 1]] and m.g_obs[0, 0, 2].tolist() == [-1, -1]
    n1 = _node(m, (0, 0, -1.0), 2, front=0)
    _cands(m, n1, [(0.2, 0, -2.3)])  # within 0.5 of ghost 0's mean -> merge, node 1 becomes a front
    assert m.g_alive[0].sum() == 2 and m.g_cnt[0, 0] == 3
    assert m.g_front[0, 0, :2].tolist() == [True, True]
    assert m.view_cand[0, 0, [0, 1, 9]].all() and m.view_cand[0, 1, 0]


def test_candidate_near_visited_node_adds_edge_not_ghost():
    m = _map()
    n0 = _node(m, (0, 0, 0), 1)
    _cands(m, n0, [(0, 0, -2.0)])
    n1 = _node(m, (5, 0, 0), 2)  # no front: disconnected until the candidate links it
    _cands(m, n1, [(0.3, 0, 0.1)])
    assert m.g_alive[0].sum() == 1
    assert m.adj[0, 0, 1] == pytest.approx(5.0) and m.adj[0, 1, 0] == pytest.approx(5.0)


def test_consume_frees_slot_for_reuse():
    m = _map(Ng=2)
    n0 = _node(m, (0, 0, 0), 1)
    _cands(m, n0, [(0, 0, -2.0), (2, 0, 0)])
    m.consume(torch.tensor([0]), torch.tensor([0]))
    assert m.g_alive[0].tolist() == [False, True] and (m.g_obs[0, 0] == -1).all()
    _cands(m, n0, [(-2, 0, 0), (0, 0, 2)])  # first reuses slot 0, second has no slot -> overflow
    assert m.g_alive[0].tolist() == [True, True]
    assert torch.allclose(m.ghost_pos[0, 0], torch.tensor([-2.0, 0, 0]))
    assert m.overflow[0] == 1


def test_pair_distances_and_pos_fts_on_chain():
    m = _map()
    n0 = _node(m, (0, 0, 0), 1)
    n1 = _node(m, (0, 0, -2.0), 2, front=0)
    n2 = _node(m, (3, 0, -2.0), 3, front=1)
    _cands(m, n2, [(3, 0, -3.0)])  # ghost 1 m in front of node 2
    _cands(m, n0, [(0, 0, 1.0)])  # ghost 1 m behind node 0
    f = m.features(n2, torch.zeros(1))  # current node 2, heading 0 (facing -z)
    pd = f["pair_dist"][0] * MAX_DIST
    v0, v1, v2, g0, g1 = 1, 2, 3, 1 + 6, 1 + 6 + 1
    assert pd[v0, v2] == pytest.approx(5.0) and pd[v1, v2] == pytest.approx(3.0)
    assert pd[v0, g0] == pytest.approx(6.0) and pd[v2, g1] == pytest.approx(6.0)
    assert pd[g0, g1] == pytest.approx(7.0) and pd[g0, g0] == 0
    assert (pd[0] == 0).all() and (pd[:, 0] == 0).all()
    p = f["pos_fts"][0]
    # ghost 0 is straight ahead: heading 0; node 1 is 3 m to -x = 90 deg counter-clockwise = 270 cw
    assert p[g0, :2].tolist() == pytest.approx([0.0, 1.0], abs=1e-5)
    assert p[v1, :2].tolist() == pytest.approx([math.sin(1.5 * math.pi), math.cos(1.5 * math.pi)], abs=1e-5)
    assert p[v0, 5] * MAX_DIST == pytest.approx(5.0) and p[v0, 6] * 10 == pytest.approx(3.0)  # 3 nodes on path
    assert p[g1, 5] * MAX_DIST == pytest.approx(6.0) and p[g1, 6] * 10 == pytest.approx(4.0)
    assert (p[0] == 0).all()
    assert f["node_mask"][0].tolist()[:4] == [True, True, True, True]
    assert f["step_ids"][0, 1:4].tolist() == [1, 2, 3]


def test_floyd_warshall_matches_networkx():
    g = torch.Generator().manual_seed(0)
    B, N = 4, 9
    w = torch.full((B, N, N), float("inf"))
    graphs = []
    for b in range(B):
        G = nx.gnp_random_graph(N, 0.35, seed=b)
        for u, v in G.edges:
            x = float(torch.rand(1, generator=g)) * 3 + 0.1
            G[u][v]["weight"] = x
            w[b, u, v] = w[b, v, u] = x
        graphs.append(G)
    w[:, torch.arange(N), torch.arange(N)] = 0
    d, hops = floyd_warshall(w)
    for b, G in enumerate(graphs):
        ref = dict(nx.all_pairs_dijkstra_path_length(G))
        for u in range(N):
            for v in range(N):
                want = ref[u].get(v, float("inf"))
                assert d[b, u, v].item() == pytest.approx(want, rel=1e-5) or (math.isinf(want) and d[b, u, v].isinf())


if __name__ == "__main__":
    pytest.main([__file__])
