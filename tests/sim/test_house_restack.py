"""``restack_scenes`` (the incremental re-stack behind ``HouseSim.reset_agents``) equals ``stack_scenes``
tensor for tensor over a random sequence of partial scene changes, and modifies the previous batch only in its
rasters, only when asked (``rasters_in_place``)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from etp_rl.sim.house import HouseSim
from etp_rl.sim.house.occupancy import occupancy_grid
from etp_rl.sim.house.scene import SceneBatch, restack_scenes, scene_tensors, stack_scenes

from .house_fixtures import box_room, two_rooms


def _assert_same(a: SceneBatch, b: SceneBatch) -> None:
    for f in SceneBatch.__dataclass_fields__:
        x, y = getattr(a, f), getattr(b, f)
        if isinstance(x, torch.Tensor):
            assert x.dtype == y.dtype and x.shape == y.shape and torch.equal(x, y), f
        elif f == "sources":
            assert len(x) == len(y) and all(p is q for p, q in zip(x, y))
        else:
            assert x == y, f


@pytest.mark.parametrize("in_place", [False, True])
def test_restack_equals_stack_over_partial_changes(in_place):
    sim = HouseSim("house_default", 1)
    pool = [sim.assets(s).tensors for s in sim.world.scene_ids("val_unseen")[:6]]
    pool += [scene_tensors(h, occupancy_grid(h, sim.world.grid_cell_m)) for h in (box_room(), two_rooms())]
    rng = np.random.default_rng(0)
    K = 8
    cur = [pool[int(i)] for i in rng.integers(0, 6, size=K)]
    batch = stack_scenes(cur)
    kinds = {"rows": 0, "rasters_shared": 0}
    for it in range(40):
        new = list(cur)
        hi = 6 if it < 25 else len(pool)  # later: small fixture houses change the padded sizes too
        for k in rng.choice(K, size=int(rng.integers(1, 4)), replace=False):
            new[int(k)] = pool[int(rng.integers(0, hi))]
        snapshot = {f: getattr(batch, f).clone() for f in SceneBatch.__dataclass_fields__
                    if isinstance(getattr(batch, f), torch.Tensor)}
        got = restack_scenes(batch, new, rasters_in_place=in_place)
        _assert_same(got, stack_scenes(new))
        for f, t in snapshot.items():  # the previous batch is untouched (but for its rasters, in place)
            if not (in_place and f in ("room_grid", "floor")):
                assert torch.equal(getattr(batch, f), t), f
        kinds["rows"] += got.boxes.shape[1] == batch.boxes.shape[1]
        kinds["rasters_shared"] += got.room_grid is batch.room_grid
        batch, cur = got, new
    assert kinds["rows"] > 10 and kinds["rasters_shared"] > 0, kinds  # the fast paths were exercised
    assert restack_scenes(batch.index(torch.arange(2)), cur[:2]).sources == tuple(cur[:2])  # sub-batch: full stack


if __name__ == "__main__":
    pytest.main([__file__])
