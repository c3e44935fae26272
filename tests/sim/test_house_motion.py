"""VLN-CE motion in HouseSim: step/turn sizes, sliding vs stop-on-collision, no wall penetration, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from etp_rl.sim import BACKENDS
from etp_rl.sim.base import MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT, SimSettings
from etp_rl.sim.house import HouseSim
from etp_rl.sim.house.motion import step_motion
from etp_rl.sim.house.occupancy import clearance_np, obstacle_rects

from .house_fixtures import box_room


def _rects(house, k=1):
    r = torch.from_numpy(obstacle_rects(house))[None].expand(k, -1, -1)
    return r, torch.ones(r.shape[:2], dtype=torch.bool)


def _step(house, pos, yaw, act, **kw):
    r, v = _rects(house, len(pos))
    args = {"forward_step_m": 0.25, "turn_angle_deg": 15.0, "radius": 0.1, "allow_sliding": True} | kw
    return step_motion(r, v, torch.tensor(pos, dtype=torch.float32), torch.tensor(yaw, dtype=torch.float32),
                       torch.tensor(act), **args)


def test_forward_and_turns():
    h = box_room()
    p, y, c = _step(h, [[2.0, 0, 2.0]] * 4, [0.0, math.pi / 2, 0.0, 0.0], [MOVE_FORWARD, MOVE_FORWARD, TURN_LEFT, STOP])
    assert torch.allclose(p[0], torch.tensor([2.0, 0, 1.75]), atol=1e-6)  # yaw 0 faces -z
    assert torch.allclose(p[1], torch.tensor([1.75, 0, 2.0]), atol=1e-6)  # yaw 90 faces -x
    assert y[2].item() == pytest.approx(math.radians(15))
    assert torch.equal(p[3], torch.tensor([2.0, 0, 2.0])) and not c.any()
    _, y, _ = _step(h, [[2.0, 0, 2.0]], [0.0], [TURN_RIGHT], turn_angle_deg=30.0)
    assert y[0].item() == pytest.approx(2 * math.pi - math.radians(30))


def test_sliding_vs_stop_at_wall():
    h = box_room()  # wall face z = 0.05; agent radius 0.1 -> can reach z = 0.15
    yaw = math.radians(30)  # heading -z, 30 deg to the left (towards -x)
    p_s, _, c_s = _step(h, [[3.0, 0, 0.3]], [yaw], [MOVE_FORWARD], allow_sliding=True)
    p_n, _, c_n = _step(h, [[3.0, 0, 0.3]], [yaw], [MOVE_FORWARD], allow_sliding=False)
    assert c_s.item() and c_n.item()
    # sliding keeps the x component of the move (0.25 sin 30 = 0.125) and stops at the wall in z
    assert p_s[0, 0].item() == pytest.approx(3.0 - 0.125, abs=1e-4)
    assert p_s[0, 2].item() >= 0.15 - 1e-5
    # no sliding: along the straight line only, never closer than the radius
    moved_n = math.hypot(p_n[0, 0].item() - 3.0, p_n[0, 2].item() - 0.3)
    moved_s = math.hypot(p_s[0, 0].item() - 3.0, p_s[0, 2].item() - 0.3)
    assert moved_n < moved_s
    assert abs((p_n[0, 0].item() - 3.0) / (p_n[0, 2].item() - 0.3 - 1e-12) - math.tan(yaw)) < 1e-3 or moved_n == 0


def test_random_walk_never_penetrates():
    sim = HouseSim("house_default", batch_size=4)
    sids = sim.world.scene_ids("train")[:2] * 2
    p = torch.cat([sim.sample_navigable_points(s, 1, seed=i) for i, s in enumerate(sids)])
    sim.reset(sids, p, torch.zeros(4))
    g = torch.Generator().manual_seed(0)
    total = torch.zeros(4, dtype=torch.long)
    for _ in range(150):
        a = torch.multinomial(torch.tensor([0.0, 0.6, 0.2, 0.2]), 4, replacement=True, generator=g)
        total += sim.step(torch.arange(4), a).long()
    for k, s in enumerate(sids):
        assert sim.clearance(s, sim.positions[k:k + 1].numpy())[0] >= 0.1 - 1e-5
    assert torch.equal(sim.collision_count, total) and total.sum() > 0


def test_partial_reset_keeps_other_agents():
    sim = HouseSim("house_default", batch_size=2)
    a, b = sim.world.scene_ids("train")[:2]
    sim.reset([a, a], torch.cat([sim.sample_navigable_points(a, 2, seed=0)]), torch.zeros(2))
    for _ in range(40):
        sim.step(torch.arange(2), torch.ones(2, dtype=torch.long))
    pos1, count1 = sim.positions[1].clone(), sim.collision_count[1].item()
    p = sim.sample_navigable_points(b, 1, seed=5)
    sim.reset_agents(torch.tensor([0]), [b], p, torch.zeros(1))
    assert sim.scene_ids == [b, a] and torch.equal(sim.positions[0], p[0]) and sim.collision_count[0] == 0
    assert torch.equal(sim.positions[1], pos1) and sim.collision_count[1].item() == count1
    with pytest.raises(ValueError, match="outside free space"):
        sim.reset_agents(torch.tensor([1]), [a], torch.tensor([[-3.0, 0.0, -3.0]]), torch.zeros(1))


def test_bad_input_errors():
    with pytest.raises(ValueError, match="unknown house world"):
        HouseSim("no_such_world")
    sim = HouseSim("house_default", batch_size=1)
    sid = sim.world.scene_ids("train")[0]
    with pytest.raises(ValueError, match="outside free space"):
        sim.reset([sid], torch.tensor([[-5.0, 0.0, -5.0]]), torch.zeros(1))
    with pytest.raises(ValueError, match="no house"):
        sim.reset(["house_default/h9999"], torch.zeros(1, 3), torch.zeros(1))
    with pytest.raises(ValueError, match="'<world>/<house>'"):
        sim.reset(["h0001"], torch.zeros(1, 3), torch.zeros(1))
    sim.reset([sid], sim.sample_navigable_points(sid, 1), torch.zeros(1))
    with pytest.raises(ValueError, match="action ids"):
        sim.step(torch.arange(1), torch.tensor([4]))
    with pytest.raises(IndexError):
        sim.step(torch.tensor([3]), torch.tensor([1]))


def test_backend_registered_and_heatmap():
    assert BACKENDS["house"] is HouseSim
    sim = HouseSim("house_default", batch_size=1, settings=SimSettings())
    sid = sim.world.scene_ids("train")[0]
    p = sim.sample_navigable_points(sid, 1, seed=3)
    sim.reset([sid], p, torch.zeros(1))
    hm = sim.navigable_heatmap(torch.arange(1))
    assert hm.shape == (1, 120, 12) and hm.dtype == torch.bool
    # monotone in distance, and agrees with a direct clearance check at bin (a=0, k) straight ahead (-z)
    assert not (hm[..., 1:] & ~hm[..., :-1]).any()
    rects = obstacle_rects(sim.house(0))
    for k in range(12):
        d = np.arange(1, 5 * (k + 1) + 1) * 0.05
        ok = clearance_np(rects, np.full_like(d, p[0, 0].item()), p[0, 2].item() - d) >= 0.1 - 1e-6
        assert bool(hm[0, 0, k]) == bool(ok.all())
    # angle bins go clockwise: bin 30 (90 deg clockwise) is +x when facing -z
    d = np.arange(1, 21) * 0.05
    ok = clearance_np(rects, p[0, 0].item() + d, np.full_like(d, p[0, 2].item())) >= 0.1 - 1e-6
    assert bool(hm[0, 30, 3]) == bool(ok.all())


if __name__ == "__main__":
    pytest.main([__file__])
