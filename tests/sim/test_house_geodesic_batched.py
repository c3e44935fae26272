"""The fast geodesic paths give the old answers exactly: directed Dijkstra on the float64 graph = undirected
on the float32 graph (distances and predecessors); ``batched_distance`` / ``HouseSim.geodesic_distance`` = one
``GeodesicGrid.distance`` per agent."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.sparse.csgraph import dijkstra

from etp_rl.sim.house import HouseSim
from etp_rl.sim.house.geodesic import GeodesicGrid, _dijkstra_classes, batched_distance
from etp_rl.sim.house.occupancy import occupancy_grid

from .house_fixtures import box_room, two_rooms


def _grids() -> list[GeodesicGrid]:
    return [GeodesicGrid(occupancy_grid(h, 0.05), 0.1) for h in (two_rooms(), two_rooms(door=False), box_room())]


def test_directed_dijkstra_equals_undirected():
    rng = np.random.default_rng(0)
    sim = HouseSim("house_default", 1)
    real = [sim.assets(s).geodesic(0.1) for s in sim.world.scene_ids("val_unseen")[:2]]
    for geo in _grids() + real:
        free = np.nonzero(geo.free.reshape(-1))[0]
        for g in rng.choice(free, 6, replace=False):
            # the graph as it was built before (float32 weights), searched undirected
            d0, p0 = dijkstra(geo.graph.astype(np.float32), directed=False, indices=int(g), return_predecessors=True)
            d0[~geo.free.reshape(-1)] = np.inf
            d1, p1 = geo.field_of_cell(int(g))
            assert np.array_equal(d0.astype(np.float32), d1) and np.array_equal(p0.astype(np.int32), p1)


def test_numba_distance_field_equals_scipy():
    """The three-queue Dijkstra gives scipy's distances bit for bit (ties settle in any order: same sums)."""
    rng = np.random.default_rng(2)
    sim = HouseSim("house_default", 1)
    sids = sim.world.scene_ids("val_unseen")[:4] + sim.world.scene_ids("train")[:4]
    n = 0
    for geo in _grids() + [sim.assets(s).geodesic(r) for s in sids for r in (0.1, 0.18)]:
        assert len(geo._wvals) <= 3  # 1, sqrt 2, sqrt 5 cells
        free = np.nonzero(geo.free.reshape(-1))[0]
        for g in rng.choice(free, 4, replace=False):
            ref = dijkstra(geo.graph.astype(np.float32), directed=False, indices=int(g))
            ref[~geo.free.reshape(-1)] = np.inf
            got = _dijkstra_classes(geo.graph.indptr, geo.graph.indices, geo._wclass, geo._wvals, geo._qoff, int(g))
            got[~geo.free.reshape(-1)] = np.inf
            assert np.array_equal(ref, got)
            n += 1
    assert n == 4 * (3 + 16)
    # the cached field serves both paths: distances first (numba), then a shortest path adds scipy's preds
    geo = GeodesicGrid(occupancy_grid(two_rooms(), 0.05), 0.1)
    g = int(np.nonzero(geo.free.reshape(-1))[0][7])
    d = geo.distance_field_of_cell(g)
    d2, pred = geo.field_of_cell(g)
    assert d2 is d and pred.dtype == np.int32 and pred[g] < 0 and (pred >= 0).sum() > 100


def test_batched_distance_equals_per_agent():
    rng = np.random.default_rng(1)
    grids = _grids()
    geos = [grids[k % 3] for k in range(7)]  # mixed houses, repeats
    P = 40
    pts = rng.uniform(-0.5, 7.0, size=(7, P, 2))  # inside, in walls (snapped), outside the grid (clipped)
    goals = rng.uniform(0.3, 3.5, size=(7, 2))
    pts[:, 0] = goals + 0.01  # same cell as the goal: straight-line distance
    pts[2, 1] = goals[2]  # exactly on the goal
    got = batched_distance(geos, pts, goals)
    for k, g in enumerate(geos):
        ref = g.distance(pts[k], goals[k])
        assert np.array_equal(np.isinf(ref), np.isinf(got[k])) and np.array_equal(ref, got[k])
    assert np.isinf(got[4]).any()  # two_rooms without a door: the other room is unreachable
    assert batched_distance([], np.zeros((0, 3, 2)), np.zeros((0, 2))).shape == (0, 3)
    with pytest.raises(ValueError, match="batched_distance"):
        batched_distance(geos[:2], pts, goals)


def test_house_sim_geodesic_distance_equals_per_agent():
    B = 6
    sim = HouseSim("house_default", B)
    sids = sim.world.scene_ids("val_unseen")[:3]
    scene_ids = [sids[b % 3] for b in range(B)]
    starts = torch.stack([sim.sample_navigable_points(s, 1, seed=b)[0] for b, s in enumerate(scene_ids)])
    sim.reset(scene_ids, starts, torch.zeros(B))
    pts = torch.cat([torch.stack([sim.sample_navigable_points(s, 9, seed=10 + b) for b, s in enumerate(scene_ids)]),
                     starts[:, None] + 0.02], 1)  # [B,10,3]
    goal = torch.stack([sim.sample_navigable_points(s, 1, seed=20 + b)[0] for b, s in enumerate(scene_ids)])
    for idx in (torch.arange(B), torch.tensor([4, 1])):
        got = sim.geodesic_distance(idx, pts[idx], goal[idx])
        for k, b in enumerate(idx.tolist()):
            geo = sim.assets(scene_ids[b]).geodesic(sim.settings.agent_radius_m)
            ref = torch.from_numpy(geo.distance(pts[b][:, [0, 2]].numpy(), goal[b][[0, 2]].numpy())).float()
            assert torch.equal(got[k], ref)
    # a partial reset moves agent 0 to another house: its cached grid must follow
    sim.reset_agents(torch.tensor([0]), [sids[1]], starts[1:2], torch.zeros(1))
    got = sim.geodesic_distance(torch.tensor([0]), pts[1:2], goal[1:2])
    assert torch.equal(got, sim.geodesic_distance(torch.tensor([1]), pts[1:2], goal[1:2]))


if __name__ == "__main__":
    pytest.main([__file__])
