"""Geodesics on the inflated free space: against Euclidean in open space, against a brute-force any-angle
visibility graph through a door, unreachable goals, and shortest paths that stay free."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
import torch

from etp_rl.sim.house import HouseSim
from etp_rl.sim.house.geodesic import GeodesicGrid
from etp_rl.sim.house.occupancy import clearance_np, obstacle_rects, occupancy_grid

from .house_fixtures import box_room, two_rooms

R = 0.1


def _free_line(rects, a, b, r=R):
    n = max(2, int(math.hypot(*(b - a)) / 0.02) + 1)
    t = np.linspace(0, 1, n)[:, None]
    p = a * (1 - t) + b * t
    return bool((clearance_np(rects, p[:, 0], p[:, 1]) >= r - 1e-6).all())


def _brute_force(house, a, b, lattice=0.25):
    """Any-angle shortest path over a lattice of free points + a, b with exact-clearance line-of-sight edges."""
    rects = obstacle_rects(house)
    W, D = house.size
    xs, zs = np.meshgrid(np.arange(0.1, W, lattice), np.arange(0.1, D, lattice), indexing="ij")
    pts = np.stack([xs.ravel(), zs.ravel()], 1)
    pts = pts[clearance_np(rects, pts[:, 0], pts[:, 1]) >= R]
    pts = np.concatenate([a[None], b[None], pts])
    g = nx.Graph()
    for i in range(len(pts)):
        for j in range(i + 1, len(pts)):
            d = math.hypot(*(pts[i] - pts[j]))
            if d < 1.6 and _free_line(rects, pts[i], pts[j]):
                g.add_edge(i, j, weight=d)
    return nx.shortest_path_length(g, 0, 1, weight="weight")


def test_open_room_is_euclidean():
    h = box_room(8.0, 6.0)
    geo = GeodesicGrid(occupancy_grid(h, 0.05), R)
    rng = np.random.default_rng(0)
    a = rng.uniform(0.5, 5.5, size=(50, 2))
    goal = np.array([4.0, 3.0])
    d = geo.distance(a, goal)
    e = np.hypot(*(a - goal).T)
    assert np.all(d >= e - 0.1) and np.all(d <= e * 1.04 + 0.1)


def test_through_door_matches_brute_force():
    h = two_rooms(door=True)
    geo = GeodesicGrid(occupancy_grid(h, 0.05), R)
    for a, b, detour in [((1.0, 3.5), (5.0, 3.5), True), ((0.5, 0.5), (5.5, 2.0), False),
                         ((2.5, 3.8), (3.6, 3.8), True)]:
        a, b = np.array(a), np.array(b)
        ref = _brute_force(h, a, b)
        got = float(geo.distance(a[None], b)[0])
        assert got == pytest.approx(ref, rel=0.025, abs=0.05), (a, b, got, ref)
        if detour:  # the wall forces a detour through the door at z in [0.5, 1.5]
            assert got > math.hypot(*(a - b)) + 1.0


def test_unreachable_is_inf():
    h = two_rooms(door=False)
    geo = GeodesicGrid(occupancy_grid(h, 0.05), R)
    assert math.isinf(geo.distance(np.array([[1.0, 2.0]]), np.array([5.0, 2.0]))[0])
    assert len(geo.shortest_path(np.array([1.0, 2.0]), np.array([5.0, 2.0]))) == 0


def test_sim_geodesic_and_shortest_path():
    sim = HouseSim("house_default", batch_size=2)
    sids = sim.world.scene_ids("val_unseen")[:2]
    p = torch.stack([sim.sample_navigable_points(s, 4, seed=i) for i, s in enumerate(sids)])  # [2,4,3]
    sim.reset(sids, p[:, 0], torch.zeros(2))
    d = sim.geodesic_distance(torch.arange(2), p, p[:, 3])
    assert d.shape == (2, 4) and torch.isfinite(d).all()
    assert d[:, 3].abs().max() < 1e-6
    assert (d + 0.1 >= (p - p[:, 3:4]).norm(dim=-1)).all()  # never shorter than the straight line
    for k in range(2):
        path = sim.shortest_path(k, p[k, 0], p[k, 3])
        assert torch.allclose(path[0], p[k, 0]) and torch.allclose(path[-1], p[k, 3])
        length = (path[1:] - path[:-1]).norm(dim=-1).sum().item()
        assert length == pytest.approx(d[k, 0].item(), rel=0.06, abs=0.15)
        rects = obstacle_rects(sim.house(k))
        for a, b in zip(path[:-1, [0, 2]].numpy(), path[1:, [0, 2]].numpy()):
            assert _free_line(rects, a, b, r=R - 0.05)  # within half a grid cell of the inflated free space


if __name__ == "__main__":
    pytest.main([__file__])
