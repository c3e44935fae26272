"""``sft.collector=ray``: the DAgger collector on Ray (TorchRL's ``RayCollector``), for ``stage=sft``.

The same env factory as the multiprocess collector (``build_env`` with each worker's share of the slots and of
the split) and the same mixing policy; ``sft.num_collectors`` remote collectors. ``ray.address`` joins a running
cluster (``ray.init(address=...)``); without it a local cluster of ``ray.num_cpus`` CPUs is started.
"""

from __future__ import annotations

import functools
from typing import Any

from omegaconf import DictConfig

from etp_rl.collectors.dagger import make_dagger_ray_collector

__all__ = ["ray_dagger_collector", "ray_init_config"]


def ray_init_config(cfg: DictConfig) -> dict[str, Any]:
    """``ray.init`` keyword arguments from the root ``ray`` settings."""
    r = cfg.get("ray") or {}
    if r.get("address"):
        return {"address": str(r["address"]), "ignore_reinit_error": True}
    return {"num_cpus": int(r.get("num_cpus") or 2), "include_dashboard": False, "ignore_reinit_error": True,
            "log_to_driver": False}


def ray_dagger_collector(cfg: DictConfig, ctx: Any, actor, *, frames: int, total_frames: int, build_env,
                         **collector_kwargs):
    """``(RayCollector, DAggerMixingPolicy)`` with ``sft.num_collectors`` remote collectors of ``num_envs / k``
    slots each (``frames`` per batch in all)."""
    s = cfg.sft
    k = int(s.num_collectors)
    num_envs = int(s.num_envs) // ctx.world_size
    if num_envs % k:
        raise ValueError(f"sft.num_envs={num_envs} (per rank) must be a multiple of sft.num_collectors={k}")
    fns = [functools.partial(build_env, cfg, split="train", num_envs=num_envs // k, subset=s.train_subset,
                             schedule="shuffle", seed=int(cfg.seed), worker_id=ctx.rank * k + w,
                             num_workers=ctx.world_size * k) for w in range(k)]
    r = cfg.get("ray") or {}
    gpus = r.get("num_gpus_per_worker")
    if gpus is None:
        gpus = 1.0 / k if ctx.device.type == "cuda" else 0
    remote = {"num_cpus": int(r.get("num_cpus_per_worker") or 1), "num_gpus": float(gpus)}
    return make_dagger_ray_collector(fns, actor, frames_per_batch=frames, total_frames=total_frames,
                                     ray_init_config=ray_init_config(cfg), remote_config=remote, **collector_kwargs)
