"""envs layer (see docs/architecture.md §2): ``TopoNavEnv``, its episode scheduling and the ``make_env`` factory."""

from __future__ import annotations

from etp_rl.envs.config import EnvConfig
from etp_rl.envs.episode_tensors import EpisodeSet, default_tokenizer, yaw_from_quaternion
from etp_rl.envs.scheduler import EpisodeScheduler
from etp_rl.envs.topo_nav import CURRENT_NODE, DATASET_INDEX, METRIC_KEYS, STOP_SCORE, TopoNavEnv
from etp_rl.envs.selection import select_episodes, subset_of
from etp_rl.envs.world import WorldParts, WorldSpec
from etp_rl.envs.factory import WORLDS, env_config, make_env

__all__ = [
    "EpisodeSet", "default_tokenizer", "yaw_from_quaternion", "EpisodeScheduler", "TopoNavEnv", "METRIC_KEYS",
    "CURRENT_NODE", "DATASET_INDEX", "STOP_SCORE", "EnvConfig", "WORLDS", "WorldParts", "WorldSpec", "env_config",
    "make_env", "select_episodes", "subset_of",
]
