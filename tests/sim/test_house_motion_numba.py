"""The fused numba sub-step check of ``motion._free_fraction`` gives the same bits as the torch broadcast
``motion.free_fraction_torch`` (the reference), on random poses near walls and furniture of real houses."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from etp_rl.sim.house import HouseSim
from etp_rl.sim.house.motion import _free_fraction
from etp_rl.sim.house.motion import free_fraction_torch as _free_fraction_torch
from etp_rl.sim.house.occupancy import clearance_torch


@pytest.mark.parametrize("radius", [0.1, 0.18, 0.3])
def test_free_fraction_numba_equals_torch(radius):
    B = 64
    sim = HouseSim("house_default", B)
    sids = sim.world.scene_ids("val_unseen")[:4]
    scene_ids = [sids[b % 4] for b in range(B)]
    g = torch.Generator().manual_seed(int(radius * 100))
    pos = torch.stack([sim.sample_navigable_points(s, 1, seed=b)[0] for b, s in enumerate(scene_ids)])
    sim.reset(scene_ids, pos, torch.zeros(B))
    rects, valid = sim._batch.obstacles, sim._batch.obstacle_valid
    hits = 0
    for rep in range(6):
        yaw = torch.rand(B, generator=g) * 2 * math.pi
        step = [0.25, 1.0, 3.0, 0.013][rep % 4]  # long moves reach walls; odd lengths
        mx, mz = -torch.sin(yaw) * step, -torch.cos(yaw) * step
        x0, z0 = pos[:, 0] + torch.randn(B, generator=g) * 0.3, pos[:, 2] + torch.randn(B, generator=g) * 0.3
        for n in (1, 25, 37):
            got = _free_fraction(rects, valid, x0, z0, mx, mz, radius, n)
            ref = _free_fraction_torch(rects, valid, x0, z0, mx, mz, radius, n)
            assert got.dtype == ref.dtype and torch.equal(got, ref)
            hits += int(((ref > 0) & (ref < 1)).sum())
        # sub-batches with padding rows and an empty batch
        idx = torch.arange(0, B, 3)
        got = _free_fraction(rects[idx], valid[idx], x0[idx], z0[idx], mx[idx], mz[idx], radius, 25)
        assert torch.equal(got, _free_fraction_torch(rects[idx], valid[idx], x0[idx], z0[idx], mx[idx], mz[idx],
                                                     radius, 25))
    assert hits > 20  # partial moves (contact inside the move) were compared, not only all-free / all-blocked
    e = torch.zeros(0)
    assert _free_fraction(rects[:0], valid[:0], e, e, e, e, radius, 25).shape == (0,)


def test_free_fraction_on_the_float32_threshold():
    """A point whose clearance lies between float32(radius - 1e-6) and the float64 threshold is free, as in
    torch (the Python scalar is compared in float32)."""
    r = 0.18
    thr = np.float32(r - 1e-6)
    assert float(thr) < r - 1e-6
    rects = torch.tensor([[[0.0, -1.0, 1.0, 1.0]]])
    valid = torch.ones(1, 1, dtype=torch.bool)
    xs = torch.from_numpy(np.float32(1.0) + thr + np.arange(-8, 9, dtype=np.float32) * np.float32(6e-8))
    c = clearance_torch(rects, valid, xs[None], torch.zeros(1, xs.numel()))[0]
    on = xs[c == torch.tensor(thr)]
    assert on.numel()  # a point exactly on the float32 threshold
    z = torch.zeros(1)
    args = (rects, valid, on[:1], z, z, z, r, 25)  # no movement: every sub-step is that point
    assert float(_free_fraction(*args)) == 1.0 == float(_free_fraction_torch(*args))


if __name__ == "__main__":
    pytest.main([__file__])
