"""Graph-oracle waypoints: true neighbours as candidates, exact positions, noise and dropout for augmentation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from etp_rl.data.mp3d_connectivity import load_scan_graph
from etp_rl.nav.graph_oracle import GraphOracleWaypoints
from etp_rl.nav.waypoints.base import WaypointPredictor, candidate_world_positions
from etp_rl.paths import data_root
from etp_rl.sim.mp3d import MP3DGraphSim

ROOT = data_root()
pytestmark = pytest.mark.skipif(
    not (ROOT / "mp3d" / "connectivity" / "scans.txt").is_file(),
    reason=f"real MP3D graphs absent under {ROOT}; see docs/data.md §1",
)
SCAN = "2azQ1b91cZZ"


@pytest.fixture(scope="module")
def sim() -> MP3DGraphSim:
    s = MP3DGraphSim(6, scans=[SCAN])
    s.reset_nodes([SCAN] * 6, torch.tensor([0, 1, 2, 3, 4, 5]), torch.linspace(0, 5, 6))
    return s


def test_candidates_are_the_true_neighbours(sim):
    o = GraphOracleWaypoints()
    assert isinstance(o, WaypointPredictor)
    c = o(sim, torch.arange(6))
    g = load_scan_graph(SCAN)
    for k in range(6):
        got = sorted(c.nodes[k][c.mask[k]].tolist())
        assert got == np.flatnonzero(g.adj[k]).tolist()
    # the polar description reproduces the exact positions (flat floors: y may differ slightly)
    est = candidate_world_positions(sim.positions, sim.yaws, c.angle_cc, c.distance)
    m = c.mask
    assert torch.allclose(est[m][:, [0, 2]], c.positions[m][:, [0, 2]], atol=1e-4)
    assert (c.view[m] == torch.remainder(torch.round(c.angle_cc[m] / (math.pi / 6)), 12).long()).all()
    # nearest first, padding after the real ones
    d = c.distance.masked_fill(~m, float("inf"))
    assert (d[:, 1:] >= d[:, :-1]).all()


def test_max_candidates_keeps_the_nearest(sim):
    full = GraphOracleWaypoints()(sim, torch.arange(6))
    c2 = GraphOracleWaypoints(max_candidates=2)(sim, torch.arange(6))
    assert c2.mask.shape[1] == 2
    assert torch.equal(c2.nodes, full.nodes[:, :2])


def test_augmentation_noise_and_dropout(sim):
    o = GraphOracleWaypoints(noise_m=0.3, dropout=0.6)
    clean = o(sim, torch.arange(6))  # augment off -> exact
    assert torch.equal(clean.nodes, GraphOracleWaypoints()(sim, torch.arange(6)).nodes)
    g1, g2 = torch.Generator().manual_seed(1), torch.Generator().manual_seed(1)
    a, b = o(sim, torch.arange(6), augment=True, generator=g1), o(sim, torch.arange(6), augment=True, generator=g2)
    assert torch.equal(a.mask, b.mask) and torch.equal(a.positions, b.positions)  # seeded
    has_nb = clean.mask.any(1)
    kept = []
    for _ in range(30):
        c = o(sim, torch.arange(6), augment=True, generator=g1)
        assert (c.mask.any(1) == has_nb).all()  # never all dropped
        kept.append(c.mask.sum() / clean.mask.sum())
        real = c.nodes >= 0
        true = sim.packed.floor[sim.packed.rows(sim.scan_idx[:, None], c.nodes.clamp(min=0))]
        off = (c.positions - true)[real]
        assert off[:, 1].abs().max() == 0 and off.norm(dim=-1).max() < 2.0
    assert 0.3 < float(torch.stack(kept).mean()) < 0.7
    with pytest.raises(ValueError, match="dropout"):
        GraphOracleWaypoints(dropout=1.0)


if __name__ == "__main__":
    pytest.main([__file__])
