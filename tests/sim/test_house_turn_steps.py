"""``HouseSim.turn_steps`` (the controller's batched turns) gives the yaws, positions and collision counters of
the equivalent loop of ``step`` calls, bit for bit."""

from __future__ import annotations

import math

import pytest
import torch

from etp_rl.sim.base import TURN_LEFT, TURN_RIGHT, SimSettings
from etp_rl.sim.house import HouseSim


@pytest.mark.parametrize("turn_deg", [15.0, 30.0])
def test_turn_steps_equals_step_loop(turn_deg):
    B = 12
    sims = [HouseSim("house_default", B, SimSettings(turn_angle_deg=turn_deg)) for _ in range(2)]
    sid = sims[0].world.scene_ids("val_unseen")[0]
    pos = sims[0].sample_navigable_points(sid, B, seed=3)
    g = torch.Generator().manual_seed(0)
    yaw0 = torch.rand(B, generator=g) * 2 * math.pi
    yaw0[0], yaw0[1] = 0.0, 2 * math.pi - 1e-7  # wrap-around edges
    for s in sims:
        s.reset([sid] * B, pos, yaw0)
    for rep in range(4):
        idx = torch.randperm(B, generator=g)[: 9 - rep]
        n = torch.randint(0, 13, (idx.numel(),), generator=g)
        act = torch.where(torch.rand(idx.numel(), generator=g) < 0.5, TURN_LEFT, TURN_RIGHT)
        sims[0].turn_steps(idx, n, act)
        for t in range(int(n.max())):
            a = n > t
            sims[1].step(idx[a], act[a])
        assert torch.equal(sims[0].yaws, sims[1].yaws) and torch.equal(sims[0].positions, sims[1].positions)
        assert torch.equal(sims[0].collision_count, sims[1].collision_count)
    sims[0].turn_steps(torch.zeros(0, dtype=torch.long), torch.zeros(0), torch.zeros(0))  # nothing to do
    with pytest.raises(ValueError, match="TURN_LEFT"):
        sims[0].turn_steps(torch.tensor([0]), torch.tensor([2]), torch.tensor([1]))
    with pytest.raises(ValueError, match="counts"):
        sims[0].turn_steps(torch.tensor([0, 1]), torch.tensor([2]), torch.tensor([2]))


if __name__ == "__main__":
    pytest.main([__file__])
