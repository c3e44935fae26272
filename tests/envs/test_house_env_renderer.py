"""TopoNavEnv gives the same rollout (features, waypoints, expert actions) with the numba and torch renderers."""

from __future__ import annotations

import pytest
import torch

from etp_rl.envs import make_env
from etp_rl.envs.contract import ACTION_MASK, EXPERT_ACTION, NODE_UID
from etp_rl.paths import envs_root

pytestmark = pytest.mark.skipif(not (envs_root() / "house_default" / "r2r" / "val_unseen").is_dir(),
                                reason="house_default episodes not generated (run the house world generator)")


def _rollout(renderer: str, B: int = 4, steps: int = 6) -> list:
    env = make_env({"split": "val_unseen", "num_envs": B, "schedule": "sequential", "sim": {"renderer": renderer}},
                   max_episodes=B)
    assert env.sim.renderer == renderer
    gen = torch.Generator().manual_seed(0)
    td, outs = env.reset(), []
    for _ in range(steps):
        # random legal actions from a fixed generator: the same sequence iff the masks stay the same
        td = td.set("action", torch.multinomial(td[ACTION_MASK].float(), 1, generator=gen).squeeze(-1))
        out, td = env.step_and_maybe_reset(td)
        outs.append(out)
    return outs


def test_same_rollout_with_either_renderer():
    a, b = _rollout("torch"), _rollout("numba")
    for t, (x, y) in enumerate(zip(a, b)):
        assert torch.equal(x["action"], y["action"]) and torch.equal(x[EXPERT_ACTION], y[EXPERT_ACTION]), t
        for key in x.keys(include_nested=True, leaves_only=True):
            vx, vy = x[key], y[key]
            if key[-2:] == NODE_UID:  # ids are unique per env: compare which slots hold one
                vx, vy = vx > 0, vy > 0
            if vx.dtype.is_floating_point:  # the images are bit-identical, so everything downstream is too
                assert torch.equal(vx.isnan(), vy.isnan()) and torch.equal(vx.nan_to_num(), vy.nan_to_num()), (t, key)
            else:
                assert torch.equal(vx, vy), (t, key)


if __name__ == "__main__":
    pytest.main([__file__])
