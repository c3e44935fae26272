"""The fused numba renderer gives the torch renderer's images: house_default agents, hand-built rooms, view order."""

from __future__ import annotations

import math

import pytest
import torch

from etp_rl.sim.base import SimSettings
from etp_rl.sim.house import HouseSim
from etp_rl.sim.house.house_generator import generate_house
from etp_rl.sim.house.occupancy import occupancy_grid
from etp_rl.sim.house.render import render_panorama
from etp_rl.sim.house.render_numba import render_panorama_numba
from etp_rl.sim.house.scene import scene_tensors, stack_scenes

from .house_fixtures import box_room

# required agreement (the brief's floor); the kernel is meant to be exact, and the measured fractions are printed
MIN_DEPTH_MATCH = 0.999
MIN_COLOUR_MATCH = 0.995


def _agreement(a: tuple[torch.Tensor, torch.Tensor], b: tuple[torch.Tensor, torch.Tensor]) -> tuple[float, float]:
    """(fraction of pixels with all 3 colours equal, fraction with |depth difference| <= 1e-4 m)."""
    assert a[0].shape == b[0].shape and a[1].shape == b[1].shape
    assert a[0].dtype == b[0].dtype == torch.uint8 and a[1].dtype == b[1].dtype == torch.float32
    colour = (a[0] == b[0]).all(dim=2).float().mean().item()
    depth = ((a[1] - b[1]).abs() <= 1e-4).float().mean().item()
    return colour, depth


def _check(a, b, what: str) -> None:
    colour, depth = _agreement(a, b)
    exact = (a[1] == b[1]).float().mean().item()
    print(f"{what}: colour equal on {colour:.6%} of pixels, depth within 1e-4 m on {depth:.6%} (bit-equal {exact:.6%})")
    assert colour >= MIN_COLOUR_MATCH and depth >= MIN_DEPTH_MATCH, (
        f"{what}: numba vs torch colour equal on {colour:.4%} (need {MIN_COLOUR_MATCH:.1%}), depth on {depth:.4%} "
        f"(need {MIN_DEPTH_MATCH:.1%})")


@pytest.fixture(scope="module")
def house_batch():
    """12 agents in 6 distinct house_default train houses, random navigable points and headings."""
    sim = HouseSim("house_default", batch_size=12, renderer="torch")
    sids = [sim.world.scene_ids("train")[k % 6] for k in range(12)]
    pos = torch.cat([sim.sample_navigable_points(s, 1, seed=k) for k, s in enumerate(sids)])
    sim.reset(sids, pos, torch.rand(12, generator=torch.Generator().manual_seed(3)) * 2 * math.pi)
    return sim._batch, sim.positions, sim.yaws


@pytest.mark.parametrize("width,height,layers", [(32, None, 2), (64, None, 2), (24, 40, 3)])
def test_matches_torch_on_house_default(house_batch, width, height, layers):
    scene, pos, yaw = house_batch
    kw = {"width": width, "height": height, "num_layers": layers, "depth_max_m": 8.0}
    _check(render_panorama(scene, pos, yaw, **kw), render_panorama_numba(scene, pos, yaw, **kw),
           f"house_default 12 agents {width}x{height or width} L={layers}")


def test_matches_torch_generated_houses_and_odd_settings():
    hs = [generate_house(f"t{i}", 200 + i) for i in range(3)]
    sts = [scene_tensors(h, occupancy_grid(h)) for h in hs]
    pos = torch.tensor([[h.rooms[-1].centre[0], 0.0, h.rooms[-1].centre[1]] for h in hs])
    yaw = torch.tensor([0.0, 2.5, 5.9])
    kw = {"width": 17, "height": 21, "hfov_deg": 75.0, "sensor_height_m": 0.9, "depth_min_m": 0.2,
          "depth_max_m": 5.0, "num_views": 8, "num_layers": 1}
    scene = stack_scenes(sts)
    _check(render_panorama(scene, pos, yaw, **kw), render_panorama_numba(scene, pos, yaw, **kw),
           "3 generated houses, odd sizes and settings")


def test_known_answers_box_room():
    """Depth at the known walls and box face of a hand-built room (as tests/sim/test_house_render.py)."""
    box = ("bookshelf", (1.5, 0.0, 0.5, 2.5, 2.0, 0.8))
    for objects in ((), (box,)):
        h = box_room(6.0, 4.0, objects=objects)
        scene = stack_scenes([scene_tensors(h, occupancy_grid(h))])
        pos, yaw = torch.tensor([[2.0, 0.0, 1.5]]), torch.zeros(1)
        rgb, depth = render_panorama_numba(scene, pos, yaw, width=32)
        assert rgb.shape == (1, 12, 3, 32, 32) and depth.shape == (1, 12, 1, 32, 32)
        mid = depth[0, :, 0, 16, 10:22]
        for v, d in {3: 1.95, 6: 2.45, 9: 3.95}.items():
            assert torch.allclose(mid[v], torch.full_like(mid[v], d), atol=1e-3), (v, mid[v])
        front = 0.7 if objects else 1.45  # the box's face at z = 0.8, else the wall at z = 0.05
        assert depth[0, 0, 0, 15, 16].item() == pytest.approx(front, abs=1e-3)
        _check(render_panorama(scene, pos, yaw, width=32), (rgb, depth), f"box room, {len(objects)} objects")


def test_views_rotate_with_yaw():
    h = generate_house("t", 11)
    scene = stack_scenes([scene_tensors(h, occupancy_grid(h))])
    c = h.rooms[0].centre
    p = torch.tensor([[c[0], 0.0, c[1]]])
    rgb0, d0 = render_panorama_numba(scene, p, torch.zeros(1), width=32)
    rgb1, d1 = render_panorama_numba(scene, p, torch.tensor([math.radians(90)]), width=32)
    assert torch.allclose(d0[0, 3], d1[0, 0], atol=1e-4)  # view 3 (90 deg left) at yaw 0 = view 0 at yaw 90
    assert (rgb0[0, 3].int() - rgb1[0, 0].int()).abs().float().mean() < 1.0


def test_house_sim_renderer_option():
    sims = {r: HouseSim("house_default", batch_size=2, settings=SimSettings(image_size=16), renderer=r)
            for r in ("torch", "numba")}
    assert HouseSim("house_default").renderer == "numba"  # the default
    sid = sims["torch"].world.scene_ids("train")[0]
    p = sims["torch"].sample_navigable_points(sid, 2, seed=1)
    out = {}
    for r, sim in sims.items():
        sim.reset([sid, sid], p, torch.tensor([0.4, 4.0]))
        tm: dict[str, float] = {}
        out[r] = sim.panorama(torch.arange(2), timings=tm)
        assert set(tm) == {"cast", "shade"}
    assert torch.equal(out["torch"][0], out["numba"][0]) and torch.equal(out["torch"][1], out["numba"][1])
    with pytest.raises(ValueError, match="renderer='opengl'"):
        HouseSim("house_default", renderer="opengl")


def test_empty_batch():
    h = box_room()
    scene = stack_scenes([scene_tensors(h, occupancy_grid(h))]).index(torch.arange(0))
    rgb, depth = render_panorama_numba(scene, torch.zeros(0, 3), torch.zeros(0), width=8)
    assert rgb.shape == (0, 12, 3, 8, 8) and depth.shape == (0, 12, 1, 8, 8)


if __name__ == "__main__":
    pytest.main([__file__])
