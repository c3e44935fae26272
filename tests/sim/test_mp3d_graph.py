"""MP3DGraphSim on the real Matterport3D graphs: loading rules, motion, geodesics, batching, bad input."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest
import torch

from etp_rl.data.mp3d_connectivity import MissingDataError, load_scan_graph, scene_split
from etp_rl.paths import data_root
from etp_rl.sim.base import MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT
from etp_rl.sim.mp3d import MP3DGraphSim, heading_to_yaw, yaw_to_target
from etp_rl.sim.mp3d.nearest import nearest_nodes_torch

ROOT = data_root()
pytestmark = pytest.mark.skipif(
    not (ROOT / "mp3d" / "connectivity" / "scans.txt").is_file(),
    reason=f"real MP3D graphs absent under {ROOT}; put them there or set $ETP_RL_DATA_ROOT "
    "(docs/data.md §1; `python -m etp_rl.data.verify` lists what is missing)",
)
VAL = ["2azQ1b91cZZ", "8194nk5LbLH", "zsNo4HB9uLZ"]


@pytest.fixture(scope="module")
def sim() -> MP3DGraphSim:
    return MP3DGraphSim(4, scans=VAL)


def test_split_statistics_match_the_data_readme():
    # docs/data.md: val 11 scans, 952 included viewpoints, 1858 edges with both ends included
    scans = scene_split("val_unseen")
    gs = [load_scan_graph(s) for s in scans]
    assert len(scans) == 11
    assert sum(g.num_nodes for g in gs) == 952
    assert sum(g.num_edges for g in gs) == 1858


def test_pose_conversion_known_example():
    # docs/data.md example: zsNo4HB9uLZ viewpoint 61c98135..., pose t = (15.069, 4.485, 1.540) -> (x, z, -y)
    g = load_scan_graph("zsNo4HB9uLZ")
    i = next(k for k, v in enumerate(g.ids) if v.startswith("61c98135"))
    np.testing.assert_allclose(g.cam_pos[i], [15.069, 1.540, -4.485], atol=2e-3)
    entry = next(e for e in json.loads((ROOT / "mp3d/connectivity/zsNo4HB9uLZ_connectivity.json").read_text())
                 if e["image_id"] == g.ids[i])
    np.testing.assert_allclose(g.floor_pos[i, 1], g.cam_pos[i, 1] - entry["height"])


def test_geodesic_is_dijkstra_and_symmetric():
    g = load_scan_graph("2azQ1b91cZZ")
    assert np.allclose(g.dist, g.dist.T)
    assert np.all(np.diag(g.dist) == 0)
    i, j = np.nonzero(g.adj)
    assert np.all(g.dist[i, j] <= g.edge_len[i, j] + 1e-9)  # an edge is never shorter than the shortest path
    path = g.path(0, int(np.argmax(np.where(np.isfinite(g.dist[0]), g.dist[0], -1))))
    assert sum(g.edge_len[a, b] for a, b in itertools.pairwise(path)) == pytest.approx(g.dist[0, path[-1]])


def test_r2r_distance_equals_graph_path_length():
    # R2R's 'distance' field is the length of its (shortest) path on these graphs, with 3-D camera distances
    paths = json.loads((ROOT / "r2r" / "R2R_val_unseen.json").read_text())[:50]
    for p in paths:
        g = load_scan_graph(p["scan"])
        n = [g.node(v) for v in p["path"]]
        length = sum(g.edge_len[a, b] for a, b in itertools.pairwise(n))
        assert length == pytest.approx(p["distance"], abs=0.01)


def test_batched_geodesic_across_buildings(sim):
    scans = [VAL[0], VAL[1], VAL[2], VAL[0]]
    nodes = torch.tensor([0, 3, 5, 7])
    sim.reset_nodes(scans, nodes, torch.zeros(4))
    goals = torch.tensor([4, 1, 2, 2])
    goal_pos = torch.stack([torch.as_tensor(load_scan_graph(s).floor_pos[int(k)], dtype=torch.float32)
                            for s, k in zip(scans, goals)])
    d = sim.geodesic_distance(torch.arange(4), sim.positions[:, None], goal_pos)
    expect = [load_scan_graph(s).dist[int(a), int(b)] for s, a, b in zip(scans, nodes, goals)]
    np.testing.assert_allclose(d[:, 0].numpy(), expect, rtol=1e-5, atol=1e-4)
    # the contract's shortest_path runs along viewpoints and its length is the geodesic
    p = sim.shortest_path(0, sim.positions[0], goal_pos[0])
    g0 = load_scan_graph(scans[0])
    assert torch.allclose(p[0], sim.positions[0]) and torch.allclose(p[-1], goal_pos[0])
    assert len(p) == len(g0.path(0, 4))


def test_partial_reset_places_only_the_given_agents(sim):
    scans = [VAL[0], VAL[1], VAL[2], VAL[0]]
    sim.reset_nodes(scans, torch.tensor([0, 3, 5, 7]), torch.full((4,), 0.5))
    before = sim.positions.clone()
    target = torch.as_tensor(load_scan_graph(VAL[2]).floor_pos[4], dtype=torch.float32)
    sim.reset_agents(torch.tensor([1]), [VAL[2]], target[None] + torch.tensor([0.05, 0.0, 0.0]), torch.tensor([7.0]))
    assert sim.viewpoint_ids()[1] == load_scan_graph(VAL[2]).ids[4]  # snapped to the nearest viewpoint
    assert torch.equal(sim.positions[1], target)
    assert abs(float(sim.yaws[1]) - (7.0 - 2 * math.pi)) < 1e-6
    keep = torch.tensor([0, 2, 3])
    assert torch.equal(sim.positions[keep], before[keep]) and torch.allclose(sim.yaws[keep], torch.full((3,), 0.5))
    with pytest.raises(IndexError, match="agent ids"):
        sim.reset_agents(torch.tensor([4]), [VAL[0]], target[None], torch.zeros(1))
    with pytest.raises(ValueError, match="from the nearest viewpoint"):
        sim.reset_agents(torch.tensor([0]), [VAL[2]], target[None] + torch.tensor([0.0, 0.0, 50.0]), torch.zeros(1))


def test_turns_and_forward_keep_heading(sim):
    g = load_scan_graph(VAL[0])
    a = 0
    b = int(np.flatnonzero(g.adj[a])[0])
    yaw = float(yaw_to_target(torch.as_tensor(g.floor_pos[b] - g.floor_pos[a])))
    sim.reset_nodes([VAL[0]] * 4, torch.tensor([a, a, a, a]), torch.full((4,), yaw))
    col = sim.step(torch.arange(4), torch.tensor([MOVE_FORWARD, TURN_LEFT, TURN_RIGHT, STOP]))
    assert not col[0]
    assert sim.nodes.tolist() == [b, a, a, a]
    turn = math.radians(sim.settings.turn_angle_deg)
    y = sim.yaws
    assert y[0] == pytest.approx(yaw % (2 * math.pi), abs=1e-5)  # heading kept along the edge
    assert float(torch.remainder(y[1] - yaw, 2 * math.pi)) == pytest.approx(turn, abs=1e-5)
    assert float(torch.remainder(yaw - y[2], 2 * math.pi)) == pytest.approx(turn, abs=1e-5)
    # facing away from every neighbour by more than the cone -> collided, no move
    sim.reset_nodes([VAL[0]] * 4, torch.tensor([a] * 4), torch.full((4,), yaw))
    nb = torch.as_tensor(g.floor_pos[np.flatnonzero(g.adj[a])] - g.floor_pos[a], dtype=torch.float32)
    nb_yaw = yaw_to_target(nb)
    cand = torch.linspace(0, 2 * math.pi, 73)[:-1]
    off = torch.remainder(cand[:, None] - nb_yaw[None] + math.pi, 2 * math.pi) - math.pi
    free = cand[(off.abs() > sim.forward_cone).all(1)]
    if free.numel():
        sim.move_to(torch.tensor([0]), torch.tensor([a]), free[:1])
        assert sim.step(torch.tensor([0]), torch.tensor([MOVE_FORWARD]))[0]
        assert sim.nodes[0] == a


def test_exact_lookup_and_nearest_rule_agree_with_the_data_layer(sim):
    from etp_rl.data.r2r_graph import _nearest

    pk = sim.packed
    s = torch.tensor([0, 1, 2])
    nodes = torch.tensor([[0, 5, 9], [1, 2, 3], [4, 6, 8]])
    pts = pk.floor[pk.rows(s[:, None], nodes)]
    hit = pk.exact_nodes(s, pts)
    same = pk.floor[pk.rows(s[:, None], hit)]
    assert torch.equal(same, pts)  # a viewpoint (or one at the very same spot)
    assert (pk.exact_nodes(s, pts + 0.3) == -1).all()
    gen = torch.Generator().manual_seed(0)
    q = pts + torch.randn(pts.shape, generator=gen) * torch.tensor([1.0, 0.2, 1.0])
    n, err, _ = pk.nearest_nodes(s, q, 1.0)
    for k in range(3):
        n2, e2, _ = _nearest(load_scan_graph(VAL[k]), q[k].double().numpy(), 1.0)
        assert n[k].tolist() == n2.tolist()
        np.testing.assert_allclose(err[k].numpy(), e2, atol=1e-4)


def test_heading_to_yaw_convention():
    # R2R heading 0 faces +y (MP3D) = -z (Habitat) = yaw 0; heading pi/2 (turned right) faces +x = yaw 3pi/2
    assert float(heading_to_yaw(0.0)) == pytest.approx(0.0)
    assert float(heading_to_yaw(math.pi / 2)) == pytest.approx(1.5 * math.pi)
    assert float(yaw_to_target(torch.tensor([1.0, 0.0, 0.0]))) % (2 * math.pi) == pytest.approx(1.5 * math.pi)


def test_snapping_and_bad_input(sim):
    g = load_scan_graph(VAL[1])
    p = torch.as_tensor(g.floor_pos[[2, 6, 1, 0]], dtype=torch.float32) + torch.tensor([0.3, 0.05, -0.2])
    sim.reset([VAL[1]] * 4, p, torch.zeros(4))
    assert sim.nodes.tolist() == [2, 6, 1, 0]
    with pytest.raises(ValueError, match="from the nearest viewpoint"):
        sim.reset([VAL[1]] * 4, p + torch.tensor([0.0, 5.0, 0.0]), torch.zeros(4))
    with pytest.raises(KeyError, match="not in this graph set"):
        sim.reset_nodes(["17DRP5sb8fy"] * 4, torch.zeros(4, dtype=torch.long), torch.zeros(4))
    with pytest.raises(KeyError, match="not an included viewpoint of scan"):
        sim.reset_viewpoints([VAL[1]] * 4, ["deadbeef"] * 4, torch.zeros(4))
    with pytest.raises(IndexError, match="out of range"):
        sim.reset_nodes([VAL[1]] * 4, torch.tensor([0, 0, 0, 10_000]), torch.zeros(4))
    with pytest.raises(MissingDataError, match="no connectivity graph for scan 'NOPE'"):
        MP3DGraphSim(1, scans=["NOPE"])
    with pytest.raises(NotImplementedError, match="graph_features"):
        sim.panorama(torch.arange(4))


def _torch_nearest(pk, scan: torch.Tensor, pts: torch.Tensor, floor_tol_m: float):
    return nearest_nodes_torch(pk.floor, pk.node_off, pk.n_nodes, scan, pts, floor_tol_m)


def test_nearest_kernel_equals_torch_search(sim):
    """Node, horizontal error and vertical offset bit-equal to the dense torch search: points near viewpoints, far
    off them, on no floor (off by metres vertically), repeated, and in the same 1 cm cell."""
    pk = sim.packed
    g = torch.Generator().manual_seed(1)
    P = 3000
    scan = torch.randint(0, len(VAL), (P,), generator=g)
    base = pk.floor[pk.node_off[scan] + (torch.rand(P, generator=g) * pk.n_nodes[scan]).long()]
    pts = base + torch.randn(P, 3, generator=g) * torch.tensor([1.5, 0.6, 1.5])
    pts[::7, 1] += 4.0  # between floors: the off-floor fallback cost
    pts[1::50] = pts[::50]  # repeats (the kernel reuses the previous answer)
    pts[2::50] = pts[::50] + 1e-4
    for tol in (1.0, 0.3):
        got = pk.nearest_nodes(scan, pts[:, None], tol)
        want = _torch_nearest(pk, scan, pts, tol)
        for a, b in zip(got, want):
            assert torch.equal(a[:, 0], b)


def test_geodesic_off_viewpoints_equals_direct_search(sim):
    """Off-viewpoint points (nearest-node search) give the direct computation's distances, repeats included."""
    sim.reset_nodes(VAL + VAL[:1], torch.tensor([0, 3, 5, 1]), torch.zeros(4))
    g = torch.Generator().manual_seed(0)
    idx = torch.arange(4)
    pk = sim.packed
    base = pk.floor[pk.rows(sim.scan_idx[:, None], torch.randint(0, 20, (4, 6), generator=g))]
    pts = base + torch.randn(4, 6, 3, generator=g) * torch.tensor([0.8, 0.05, 0.8])
    pts[:, 3] = 0.0  # dead-ghost style zeros
    pts[:, 4] = pts[:, 2]  # exact repeat
    pts[:, 5] = pts[:, 2] + 1e-4  # same 1 cm cell, different point
    goal = pts[:, 0] + 0.3
    for _ in range(2):  # the second round repeats the same queries
        got = sim.geodesic_distance(idx, pts, goal)
        scan = sim.scan_idx
        pn = pk.nearest_nodes(scan, pts, sim.floor_tol_m)[0]
        exact = pk.exact_nodes(scan, pts)
        pn = torch.where(exact >= 0, exact, pn)
        gn = pk.nearest_nodes(scan, goal[:, None], sim.floor_tol_m)[0]
        p_off = (pts - pk.floor[pk.rows(scan[:, None], pn)]).norm(dim=-1)
        g_off = (goal - pk.floor[pk.rows(scan, gn[:, 0])]).norm(dim=-1)
        want = pk.dist(scan[:, None], pn, gn) + p_off + g_off[:, None]
        assert torch.equal(got, want)


if __name__ == "__main__":
    pytest.main([__file__])
