from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest
import torch

from etp_rl.nav.waypoints import (
    DepthGeometricPredictor, bins_to_candidates, candidate_world_positions, free_range_per_angle,
    heatmap_from_free_range, nms_peaks, sample_in_sector,
)
from etp_rl.perception import render_panorama
from etp_rl.sim.base import SimSettings

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "envs"))
from _box_sim import BoxSim  # noqa: E402


def test_bin_conventions():
    c = bins_to_candidates(torch.tensor([[0, 10, 30, 115]]), torch.tensor([[0, 3, 11, 5]]), torch.ones(1, 4).bool())
    assert torch.allclose(c.angle_cc, torch.tensor([[0.0, 2 * math.pi - math.pi / 6, 1.5 * math.pi,
                                                     2 * math.pi - 115 * math.pi / 60]]), atol=1e-5)
    assert c.view.tolist() == [[0, 11, 9, 0]]  # bin 115 (345 deg cw = 15 deg ccw) rounds to view 0
    assert torch.allclose(c.distance, torch.tensor([[0.25, 1.0, 3.0, 1.5]]))


def test_candidate_world_positions():
    pos, yaw = torch.tensor([[1.0, 0.5, -2.0]]), torch.zeros(1)
    out = candidate_world_positions(pos, yaw, torch.tensor([[0.0, math.pi / 2]]), torch.tensor([[2.0, 1.0]]))
    assert torch.allclose(out, torch.tensor([[[1.0, 0.5, -4.0], [0.0, 0.5, -2.0]]]), atol=1e-5)


def test_nms_single_peak_wraps_and_suppresses():
    lg = torch.full((1, 120, 12), -20.0)
    lg[0, 119, 4] = 10.0  # peak next to the wrap
    lg[0, 2, 4] = 9.0  # within +-5 rows across the wrap: suppressed
    lg[0, 60, 8] = 8.0
    a, d, m = nms_peaks(lg, 5)
    assert a[0, 0] == 119 and d[0, 0] == 4
    assert 2 not in a[0][m[0]].tolist()
    assert a[0, 1] == 60 and d[0, 1] == 8


def test_nms_never_picks_minus_inf_and_caps_at_five():
    lg = torch.full((2, 120, 12), float("-inf"))
    lg[0, 10, 3] = 1.0
    lg[1] = torch.randn(120, 12)
    a, d, m = nms_peaks(lg, 5)
    assert m[0].tolist() == [True, False, False, False, False] and a[0, 0] == 10
    assert m[1].all() and m.shape == (2, 5)


def test_sector_sampling_stays_in_sector_and_navigable():
    free = torch.full((1, 120), 2.0)
    free[0, 25:36] = 9.0
    lg = heatmap_from_free_range(free)
    a, d, m = nms_peaks(lg, 5, (7.0, 8.0))
    g = torch.Generator().manual_seed(0)
    for _ in range(5):
        a2, d2 = sample_in_sector(lg, a, m, g)
        sector = torch.div(a + 5, 10, rounding_mode="floor")
        assert torch.equal(torch.div(a2 + 5, 10, rounding_mode="floor") % 12, sector % 12)
        assert torch.isfinite(lg[0, a2[0], d2[0]]).all()


def test_free_range_in_box_room_known_answer():
    sim = BoxSim(1, SimSettings(image_size=64))
    sim.reset(["box_10_8"], torch.tensor([[5.0, 0.0, -4.0]]), torch.zeros(1))
    views = render_panorama(sim, torch.arange(1))
    s = sim.settings
    free = free_range_per_angle(views.depth, hfov_deg=s.hfov_deg, sensor_height_m=s.sensor_height_m,
                                max_depth_m=s.depth_max_m)
    # facing -z: wall at z=-8 (4 m); clockwise 90 deg = +x: wall at x=10 (5 m); 180: 4 m; 270: 5 m
    for b, want in ((0, 4.0), (30, 5.0), (60, 4.0), (90, 5.0)):
        assert abs(float(free[0, b]) - want) < 0.1, (b, float(free[0, b]))


def test_depth_predictor_candidates_are_reachable_in_box():
    sim = BoxSim(3, SimSettings(image_size=32))
    sim.reset(["box_10_8", "box_4_3", "box_10_8"], torch.tensor([[5.0, 0, -4], [2.0, 0, -1.5], [1.0, 0, -1]]),
              torch.tensor([0.0, 1.0, 2.0]))
    idx = torch.arange(3)
    c = DepthGeometricPredictor()(sim, idx, render_panorama(sim, idx))
    assert c.mask.any(1).all() and c.mask.sum(1).max() <= 5
    p = candidate_world_positions(sim.positions, sim.yaws, c.angle_cc, c.distance)
    size = torch.tensor([[10.0, 8.0], [4.0, 3.0], [10.0, 8.0]])
    inside = (p[..., 0] > 0.1) & (p[..., 0] < size[:, None, 0] - 0.1) & (p[..., 2] < -0.1) & \
             (p[..., 2] > -size[:, None, 1] + 0.1)
    assert inside[c.mask].all()


def test_learned_predictor_roundtrip_and_candidates(tmp_path):
    from etp_rl.nav.waypoints.learned import LearnedWaypointPredictor, WaypointNet, depth_input

    torch.manual_seed(0)
    net = WaypointNet(hidden=8)
    path = tmp_path / "wp.pt"
    torch.save({"state_dict": net.state_dict(), "net_kwargs": {"rows": 8, "cols": 10, "hidden": 8}}, path)
    pred = LearnedWaypointPredictor.load(path)
    sim = BoxSim(2, SimSettings(image_size=32))
    sim.reset(["box_10_8"] * 2, torch.tensor([[5.0, 0, -4], [2.0, 0, -2]]), torch.zeros(2))
    views = render_panorama(sim, torch.arange(2))
    x = depth_input(views.depth, 10.0)
    assert x.shape == (2, 8, 120)
    assert torch.allclose(pred.net(x), net(x))
    c = pred(sim, torch.arange(2), views)
    assert c.mask.shape == (2, 5) and (c.distance[c.mask] >= 0.5).all()
    with pytest.raises(FileNotFoundError, match="train_waypoints"):
        LearnedWaypointPredictor.load(tmp_path / "missing.pt")


def test_learned_predictor_defaults_to_the_worlds_own_weights():
    from etp_rl.nav.waypoints.learned import LearnedWaypointPredictor

    assert LearnedWaypointPredictor.load(None).net.rows > 0  # envs/house_default/waypoint_predictor.pt
    # a world without its own weights says so (no silent use of another world's predictor)
    with pytest.raises(FileNotFoundError, match=r"house_r2rlang/waypoint_predictor\.pt.*--world house_r2rlang"):
        LearnedWaypointPredictor.load(None, world="house_r2rlang")


@pytest.mark.parametrize("shape", [(32, 64, 64), (5, 32, 32), (3, 24, 40), (2, 8, 8)])
def test_free_range_kernel_bit_equal_to_torch(shape):
    """The fused numba free-range pass equals the eager-torch reference bit for bit, incl. pixels exactly at
    the thresholds (max range, sensor range) and empty (obstacle-free) columns."""
    from etp_rl.nav.waypoints.depth_geometric import free_range_per_angle_torch

    K, H, W = shape
    g = torch.Generator().manual_seed(K * H + W)
    d = torch.rand(K, 12, 1, H, W, generator=g) * 11.0
    d[d > 9.99] = 10.0
    d[0, 0, 0, :, : W // 2] = 10.0 * 0.999  # exactly at the max-range threshold
    d[-1, 1] = 10.0  # a view that sees nothing
    kw = dict(hfov_deg=90.0, sensor_height_m=1.25, max_depth_m=10.0)
    a, b = free_range_per_angle(d, **kw), free_range_per_angle_torch(d, **kw)
    assert a.dtype == b.dtype == torch.float32 and a.shape == (K, 120)
    assert torch.equal(a, b)


if __name__ == "__main__":
    pytest.main([__file__])
