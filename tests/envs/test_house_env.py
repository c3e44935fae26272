"""TopoNavEnv on the default house world (skips where the world's episode files are absent)."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from etp_rl.envs import make_env
from etp_rl.envs.contract import ACTION_MASK, EXPERT_ACTION
from etp_rl.paths import envs_root

pytestmark = pytest.mark.skipif(not (envs_root() / "house_default" / "r2r" / "val_unseen").is_dir(),
                                reason="house_default episodes not generated (run the house world generator)")

N = 8


def _env(B=8, **kw):
    return make_env({"split": "val_unseen", "num_envs": B, "schedule": "sequential", **kw}, max_episodes=N)


def _play(env, policy):
    td, res = env.reset(), {}
    for _ in range(200):
        out, td = env.step_and_maybe_reset(policy(td))
        done = out["next", "done"].squeeze(-1) & (out["dataset_index"] >= 0)
        for r in done.nonzero().flatten().tolist():
            res[int(out["dataset_index"][r])] = float(out["next", "metrics", "success"][r])
        if env.exhausted and not (td["dataset_index"] >= 0).any():
            break
    assert sorted(res) == list(range(N))
    return sum(res.values()) / N


def test_house_specs():
    check_env_specs(_env(B=2))


def test_house_expert_succeeds_random_does_not():
    sr_expert = _play(_env(), lambda td: td.set("action", td[EXPERT_ACTION].clone()))
    gen = torch.Generator().manual_seed(0)
    sr_random = _play(_env(), lambda td: td.set(
        "action", torch.multinomial(td[ACTION_MASK].float(), 1, generator=gen).squeeze(-1)))
    assert sr_expert >= 0.9
    assert sr_random <= sr_expert - 0.5


if __name__ == "__main__":
    pytest.main([__file__])
