"""DAgger: a mixing policy around any actor, and a TorchRL collector that uses it.

Works with any env that writes an ``expert_action`` observation. At each step the executed action is the
expert's with probability ``beta`` and the actor's sample otherwise (the reference samples at T = 1,
docs/reference.md §7). ``beta`` is a registered buffer, so it travels with weight sync to worker processes.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.collectors import Collector
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType

__all__ = ["teacher_ratio", "DAggerMixingPolicy", "make_dagger_collector", "make_dagger_ray_collector"]


def teacher_ratio(
    iteration: int, *, initial: float = 0.75, decay_interval: int = 2000, floor: float = 0.15, minimum: float = 0.0
) -> float:
    """Expert probability p = initial^(floor(iteration / decay_interval) + 1), cut to 0 once p <= floor, then
    raised to at least ``minimum``.

    Reference (docs/reference.md §7): initial 0.75, decay_interval 2000 (R2R) / 5000 (RxR), floor 0.15, no minimum.
    ``floor=0`` disables the cut; ``minimum > 0`` keeps the teacher acting on that share of the steps for good.
    """
    if iteration < 0 or decay_interval <= 0:
        raise ValueError(f"need iteration >= 0 and decay_interval > 0, got {iteration}, {decay_interval}")
    if not 0.0 <= minimum <= 1.0:
        raise ValueError(f"need 0 <= minimum <= 1, got {minimum}")
    p = initial ** (math.floor(iteration / decay_interval) + 1)
    return max(0.0 if p <= floor else p, minimum)


class DAggerMixingPolicy(TensorDictModuleBase):
    """Runs ``actor``, then replaces its action by ``expert_action`` with probability ``beta`` per sample.

    Writes ``used_expert`` (bool, same shape as the action). The actor's ``*_log_prob`` output, if any, is
    removed: it would describe the actor's sample, not the executed (mixed) action.
    """

    def __init__(
        self,
        actor: TensorDictModuleBase,
        beta: float = 1.0,
        *,
        expert_key: NestedKey = "expert_action",
        action_key: NestedKey = "action",
        used_expert_key: NestedKey = "used_expert",
    ) -> None:
        super().__init__()
        self.actor = actor
        self.expert_key, self.action_key, self.used_expert_key = expert_key, action_key, used_expert_key
        self.in_keys = list(dict.fromkeys([*actor.in_keys, expert_key]))
        self._log_prob_keys = [k for k in actor.out_keys if str(k).endswith("log_prob")]
        self.out_keys = [k for k in actor.out_keys if k not in self._log_prob_keys] + [used_expert_key]
        self.register_buffer("beta", torch.tensor(float(beta)))

    def set_beta(self, beta: float) -> None:
        """In-place update, so a collector sharing this module (or its weights) sees it."""
        self.beta.fill_(float(beta))

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        tensordict = self.actor(tensordict)
        action = tensordict.get(self.action_key)
        expert = tensordict.get(self.expert_key).to(action.dtype)
        use = torch.rand(action.shape, device=action.device) < self.beta
        tensordict.set(self.action_key, torch.where(use, expert, action))
        tensordict.set(self.used_expert_key, use)
        for k in self._log_prob_keys:
            tensordict.pop(k, None)
        return tensordict


def make_dagger_collector(
    create_env_fn: Callable[[], EnvBase] | EnvBase,
    actor: TensorDictModuleBase,
    *,
    frames_per_batch: int,
    total_frames: int = -1,
    beta: float = 1.0,
    **collector_kwargs,
) -> tuple[Collector, DAggerMixingPolicy]:
    """A ``torchrl.collectors.Collector`` driven by ``DAggerMixingPolicy(actor, beta)`` (random exploration).

    ``policy_device`` / ``env_device`` / ``storing_device`` in ``collector_kwargs`` go to the collector, which
    moves each step's observations to the policy's device and the actions back; the mixing policy (its ``beta``
    buffer included) is put on ``policy_device``."""
    policy = DAggerMixingPolicy(actor, beta)
    if collector_kwargs.get("policy_device") is not None:
        policy = policy.to(collector_kwargs["policy_device"])
    collector_kwargs.setdefault("auto_register_policy_transforms", False)
    collector_kwargs.setdefault("exploration_type", ExplorationType.RANDOM)
    collector = Collector(
        create_env_fn, policy, frames_per_batch=frames_per_batch, total_frames=total_frames, **collector_kwargs
    )
    return collector, policy


def make_dagger_ray_collector(
    create_env_fns: list[Callable[[], EnvBase]],
    actor: TensorDictModuleBase,
    *,
    frames_per_batch: int,
    total_frames: int = -1,
    beta: float = 1.0,
    ray_init_config: dict | None = None,
    remote_config: dict | None = None,
    **collector_kwargs,
):
    """TorchRL's ``RayCollector``: one remote ``Collector`` per env factory (Ray actors, on a local or a real Ray
    cluster), each driven by a copy of ``DAggerMixingPolicy(actor, beta)``; batches come back stacked
    ``[len(create_env_fns), ...]`` as from ``Collector(num_collectors=k, cat_results="stack")``.

    ``collector_kwargs`` go to every remote ``Collector`` (``reset_at_each_iter``, ``exploration_type``, the
    device arguments). Remote weights (``beta`` included: it is a buffer) are refreshed by
    ``collector.update_policy_weights_()``; call it after ``set_beta`` and before the next batch.
    ``ray_init_config``: ``ray.init`` arguments (``{"address": "auto"}`` joins a running cluster, ``{"num_cpus":
    2}`` starts a local one); ``remote_config``: each remote collector's Ray resources (``num_cpus``, ``num_gpus``).
    """
    from torchrl.collectors.distributed import RayCollector  # noqa: PLC0415  (needs the ``ray`` package)

    policy = DAggerMixingPolicy(actor, beta)
    if collector_kwargs.get("policy_device") is not None:
        policy = policy.to(collector_kwargs["policy_device"])
    collector_kwargs.setdefault("auto_register_policy_transforms", False)
    collector_kwargs.setdefault("exploration_type", ExplorationType.RANDOM)
    # RayCollector sets these on every remote Collector itself (its own arguments win over collector_kwargs)
    own = {k: collector_kwargs.pop(k) for k in ("exploration_type", "reset_at_each_iter", "policy_device",
                                                "env_device", "storing_device") if k in collector_kwargs}
    collector = RayCollector(
        list(create_env_fns), policy, frames_per_batch=frames_per_batch, total_frames=total_frames, sync=True,
        num_collectors=len(create_env_fns), collector_class=Collector, collector_kwargs=collector_kwargs,
        ray_init_config=ray_init_config, remote_configs=remote_config, **own,
    )
    return collector, policy
