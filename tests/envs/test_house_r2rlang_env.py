"""The house_r2rlang world is an env config away: ``env.world=house_r2rlang`` (skips where it is not generated)."""

from __future__ import annotations

import pytest

from etp_rl.envs import env_config, make_env
from etp_rl.paths import envs_root

pytestmark = pytest.mark.skipif(not (envs_root() / "house_r2rlang" / "r2r" / "val_unseen").is_dir(),
                                reason="house_r2rlang episodes not generated (run the house world generator)")


def test_env_reads_the_r2rlang_world():
    c = env_config({"world": "house_r2rlang", "split": "val_unseen", "num_envs": 2, "schedule": "sequential"})
    env = make_env(c, max_episodes=2)
    eps = env.episodes.episodes
    assert env.sim.world.name == "house_r2rlang" and all(e.scene_id.startswith("house_r2rlang/") for e in eps)
    assert len(eps) == 2
    td = env.reset()
    assert td["dataset_index"].tolist() == [0, 1]
