"""Shared factories for the planner tests: a tiny config and seeded synthetic observations."""

from __future__ import annotations

import torch

from etp_rl.envs.contract import ObsDims, synthetic_observation
from etp_rl.models import ETPPlanner, PlannerConfig

DIMS = ObsDims(max_text_len=40, max_visited=6, max_ghosts=8, max_ghost_obs=3, rgb_dim=24, depth_dim=8)


def tiny_cfg(**kw) -> PlannerConfig:
    base = {"hidden_size": 32, "num_heads": 4, "ffn_size": 64, "num_text_layers": 2, "num_pano_layers": 1,
                "num_dpft_layers": 2, "vocab_size": 30522, "rgb_dim": DIMS.rgb_dim, "depth_dim": DIMS.depth_dim}
    base.update(kw)
    return PlannerConfig(**base)


def tiny_planner(seed: int = 0, **kw) -> ETPPlanner:
    torch.manual_seed(seed)
    return ETPPlanner(tiny_cfg(**kw))


def obs(batch: int, seed: int = 0, dims: ObsDims = DIMS, **kw):
    return synthetic_observation(batch, dims, generator=torch.Generator().manual_seed(seed), **kw)
