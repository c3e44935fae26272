"""Renderer geometry: z-depth at known walls and boxes, view order, batching, colours by room type."""

from __future__ import annotations

import math

import pytest
import torch

from etp_rl.sim.house.house_generator import generate_house
from etp_rl.sim.house.occupancy import occupancy_grid
from etp_rl.sim.house.render import render_panorama, visible_objects
from etp_rl.sim.house.scene import scene_tensors, stack_scenes

from .house_fixtures import box_room


def _render(house, pos, yaw, width=32, **kw):
    st = scene_tensors(house, occupancy_grid(house))
    n = len(pos)
    return render_panorama(stack_scenes([st] * n), torch.tensor(pos, dtype=torch.float32),
                           torch.tensor(yaw, dtype=torch.float32), width=width, **kw)


def test_depth_at_known_walls():
    h = box_room(6.0, 4.0)
    rgb, depth = _render(h, [[2.0, 0.0, 1.5]], [0.0], width=32)
    assert rgb.shape == (1, 12, 3, 32, 32) and rgb.dtype == torch.uint8
    assert depth.shape == (1, 12, 1, 32, 32)
    mid = depth[0, :, 0, 16, 10:22]  # central columns of a row just below the horizon: all on one wall
    # view 0 faces -z (wall face z = 0.05), view 3 faces -x (x = 0.05), view 6 +z (z = 3.95), view 9 +x (x = 5.95)
    expect = {0: 1.45, 3: 1.95, 6: 2.45, 9: 3.95}
    for v, d in expect.items():
        # z-depth of a fronto-parallel wall is the same in every column (cell size 0.1 m; exact here)
        assert torch.allclose(mid[v], torch.full_like(mid[v], d), atol=1e-3), (v, mid[v])


def test_floor_and_ceiling_depth_analytic():
    h = box_room(20.0, 20.0)
    _, depth = _render(h, [[10.0, 0.0, 10.0]], [0.0], width=32, sensor_height_m=1.25)
    f = 16 / math.tan(math.radians(45))
    for row in (30, 31):  # floor rows
        yc = (16 - (row + 0.5)) / f
        assert depth[0, 0, 0, row, 16].item() == pytest.approx(1.25 / -yc, rel=1e-4)
    row = 0  # ceiling at 2.5 m
    yc = (16 - 0.5) / f
    assert depth[0, 0, 0, row, 10].item() == pytest.approx((2.5 - 1.25) / yc, rel=1e-4)


def test_box_occludes_wall_and_depth_clip():
    box = ("bookshelf", (1.5, 0.0, 0.5, 2.5, 2.0, 0.8))  # front face z = 0.8, 1 m tall... 2 m tall
    h = box_room(6.0, 4.0, objects=(box,))
    _, depth = _render(h, [[2.0, 0.0, 1.5]], [0.0], width=32, depth_max_m=10.0)
    # the centre column looks straight at the box face at z = 0.8: depth 0.7 at the horizon rows
    assert depth[0, 0, 0, 15, 16].item() == pytest.approx(0.7, abs=1e-3)
    _, depth = _render(box_room(20.0, 4.0), [[1.0, 0.0, 2.0]], [-math.pi / 2], width=32, depth_max_m=5.0)
    assert depth.max().item() <= 5.0  # facing +x: the far wall is 18.95 m away, clipped


def test_view_order_counter_clockwise():
    h = generate_house("t", 11)
    c = h.rooms[0].centre
    p = [[c[0], 0.0, c[1]]]
    rgb0, d0 = _render(h, p, [0.0])
    rgb1, d1 = _render(h, p, [math.radians(90)])
    # view 3 (90 deg to the left) at yaw 0 is view 0 at yaw 90
    assert torch.allclose(d0[0, 3], d1[0, 0], atol=1e-4)
    assert (rgb0[0, 3].int() - rgb1[0, 0].int()).abs().float().mean() < 1.0


def test_batched_equals_single_and_chunking():
    hs = [generate_house(f"t{i}", 100 + i) for i in range(3)]
    sts = [scene_tensors(h, occupancy_grid(h)) for h in hs]
    pos = torch.tensor([[h.rooms[0].centre[0], 0.0, h.rooms[0].centre[1]] for h in hs])
    yaw = torch.tensor([0.3, 1.0, 2.0])
    rgb, d = render_panorama(stack_scenes(sts), pos, yaw, width=32)
    for k in range(3):
        r1, d1 = render_panorama(stack_scenes([sts[k]]), pos[k:k + 1], yaw[k:k + 1], width=32)
        assert torch.equal(r1[0], rgb[k]) and torch.allclose(d1[0], d[k])


def test_rooms_look_different():
    """Mean colours of kitchen and bedroom panoramas differ (materials by room type)."""
    means = {}
    for seed in range(20, 40):
        h = generate_house("t", seed)
        for r in h.rooms:
            if r.type in ("kitchen", "bedroom") and r.type not in means:
                rgb, _ = _render(h, [[r.centre[0], 0.0, r.centre[1]]], [0.0], width=16)
                means[r.type] = rgb[0].float().mean(dim=(0, 2, 3))
        if len(means) == 2:
            break
    assert (means["kitchen"] - means["bedroom"]).abs().max() > 10.0


def test_visible_objects_sees_box_in_front():
    box = ("couch", (1.5, 0.0, 0.5, 2.5, 0.9, 0.8))
    h = box_room(6.0, 4.0, objects=(box,))
    st = scene_tensors(h, occupancy_grid(h))
    seen = visible_objects(stack_scenes([st]), torch.tensor([[2.0, 0.0, 2.0]]), torch.zeros(1), width=16)
    assert (seen == 0).sum() >= 3  # object 0 shows in several columns
    seen_back = visible_objects(stack_scenes([st]), torch.tensor([[2.0, 0.0, 0.3]]), torch.zeros(1), width=16)
    assert (seen_back == 0).sum() >= 3  # still visible from behind it (looking back), 12 views cover 360 deg


if __name__ == "__main__":
    pytest.main([__file__])
