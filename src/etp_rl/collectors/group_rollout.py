"""Synchronised group rollouts for GRPO: G rollouts of the same start state per group, in one batch.

Works with any batched TorchRL env whose ``B = num_groups * group_size`` slots can be reset so that
the slots of one group start alike (synchronised groups: one reset and one ``env.rollout`` per batch, no collector):

- ``reset_mode="episode_ids"``: an ``EnvBase`` that takes per-slot episode ids at reset,
  ``env.reset(episode_ids=ids)`` (e.g. TopoNavEnv's group mode); slot ``i`` gets group ``i // G``.
- ``reset_mode="seed"``: gymnasium envs through TorchRL's wrappers — ``SerialEnv`` / ``ParallelEnv``
  of ``GymEnv`` (each worker reset with ``seed = seed + group_id``, via ``list_of_kwargs``), or a
  vectorised ``GymEnv(num_envs=B)`` (``reset(seed=[...])``). Members of a group then share the start
  state (and, for stochastic envs, the env's random stream); the policy's sampling makes them differ.
- ``"auto"`` picks ``"seed"`` for those gym wrappers and ``"episode_ids"`` otherwise.

The batch comes back padded as ``[B, T]`` (T = longest trajectory, ≤ ``max_steps``) with
``("collector", "mask")`` marking the valid steps (a finished slot's later rows are copies of its last
step), ``group_id`` and ``("collector", "traj_ids")`` per step, and ``episode_return`` ``[B, T, 1]``
(the sum of the valid rewards, broadcast) — ready for :class:`etp_rl.objectives.GroupAdvantage`.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from typing import Literal

import torch
from tensordict import NestedKey, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase, ExplorationType, GymLikeEnv, TransformedEnv, set_exploration_type
from torchrl.envs.batched_envs import BatchedEnvBase

__all__ = ["GroupRollout", "flatten_trajectories", "group_rollout"]

logger = logging.getLogger(__name__)

ResetMode = Literal["auto", "episode_ids", "seed"]


def _base_env(env: EnvBase) -> EnvBase:
    while isinstance(env, TransformedEnv):
        env = env.base_env
    return env


def _resolve_reset_mode(env: EnvBase, reset_mode: ResetMode) -> str:
    if reset_mode not in ("auto", "episode_ids", "seed"):
        raise ValueError(f"reset_mode must be 'auto', 'episode_ids' or 'seed', got {reset_mode!r}.")
    if reset_mode != "auto":
        return reset_mode
    return "seed" if isinstance(_base_env(env), (BatchedEnvBase, GymLikeEnv)) else "episode_ids"


def group_rollout(
    env: EnvBase,
    policy: TensorDictModuleBase,
    group_ids: torch.Tensor,
    *,
    group_size: int,
    max_steps: int,
    reset_mode: ResetMode = "auto",
    episode_ids_kwarg: str = "episode_ids",
    seed: int = 0,
    first_traj_id: int = 0,
    exploration_type: ExplorationType = ExplorationType.RANDOM,
    group_id_key: NestedKey = "group_id",
    returns_key: NestedKey = "episode_return",
    storing_device: torch.device | str | None = None,
) -> TensorDictBase:
    """Run ``len(group_ids)`` groups of ``group_size`` rollouts, each group from one start state.

    Args:
        env: a batched env with ``batch_size == [len(group_ids) * group_size]``.
        policy: the (probabilistic) policy; run under ``torch.no_grad`` and ``exploration_type``.
        group_ids: ``[num_groups]`` int, unique per group (they become episode ids or seeds).

    Keyword Args:
        group_size: G, rollouts per group; slot ``i`` belongs to ``group_ids[i // G]``.
        max_steps: step limit per rollout (longer episodes are cut; their last step stays valid).
        reset_mode: see the module docstring.
        episode_ids_kwarg: name of the reset kwarg for ``"episode_ids"`` mode.
        seed: offset added to the group id to make the reset seed in ``"seed"`` mode.
        first_traj_id: ``("collector", "traj_ids")`` of slot 0 (slot i gets ``first_traj_id + i``).
        exploration_type: ``RANDOM`` (sampling) by default; ``DETERMINISTIC`` for greedy evaluation.
        group_id_key, returns_key: output keys.
        storing_device: where the batch is returned (None: the env's device), moved there once. Each step's
            observations go to the policy's device and its actions back through
            ``env.rollout(auto_cast_to_device=True)``.

    Returns:
        TensorDict ``[B, T]`` with the env/policy entries plus ``group_id_key`` ``[B, T]``,
        ``("collector", "traj_ids")`` ``[B, T]``, ``("collector", "mask")`` ``[B, T]`` and
        ``returns_key`` ``[B, T, 1]``.
    """
    if len(env.batch_size) != 1:
        raise ValueError(f"group_rollout needs an env batched over one dim [B]; got batch_size {tuple(env.batch_size)}.")
    group_ids = torch.as_tensor(group_ids)
    if group_ids.is_floating_point() or group_ids.dtype == torch.bool:
        raise TypeError(
            f"group_ids has dtype {group_ids.dtype}; group ids must be integers (they become episode ids or seeds, "
            "and a float id would be truncated). Convert them, e.g. group_ids.long()."
        )
    group_ids = group_ids.to(torch.int64).reshape(-1)
    num_slots = env.batch_size[0]
    if group_ids.numel() * group_size != num_slots:
        raise ValueError(
            f"the env has {num_slots} slots but {group_ids.numel()} groups x group_size {group_size} = "
            f"{group_ids.numel() * group_size}; build the env with batch_size = num_groups * group_size."
        )
    slot_groups = group_ids.repeat_interleave(group_size)  # [B]
    mode = _resolve_reset_mode(env, reset_mode)
    with torch.no_grad(), set_exploration_type(exploration_type):
        if mode == "episode_ids":
            td0 = env.reset(**{episode_ids_kwarg: slot_groups.to(env.device) if env.device else slot_groups})
        else:
            seeds = [int(seed + g) for g in slot_groups.tolist()]
            if isinstance(_base_env(env), BatchedEnvBase):
                td0 = env.reset(list_of_kwargs=[{"seed": s} for s in seeds])
            elif isinstance(_base_env(env), GymLikeEnv):
                td0 = env.reset(seed=seeds)
            else:
                raise TypeError(
                    f"reset_mode='seed' needs a SerialEnv/ParallelEnv or a vectorised GymEnv; got "
                    f"{type(_base_env(env)).__name__}. Use reset_mode='episode_ids' for an env taking episode ids."
                )
        data = env.rollout(
            max_steps, policy, auto_reset=False, tensordict=td0, break_when_all_done=True,
            auto_cast_to_device=policy is not None,
        )  # [B, T]; a finished slot's later rows repeat its last step
    if storing_device is not None:  # stacked on the env's device (TorchRL's partial-step merge needs it there)
        data = data.to(storing_device)
    done = data.get(("next", "done"))
    while done.ndim > data.ndim:
        done = done.any(-1)
    prev_done = torch.cat([torch.zeros_like(done[:, :1]), done[:, :-1]], dim=1)
    valid = prev_done.long().cumsum(1) == 0  # [B, T]: steps up to and including the first done
    reward = data.get(("next", "reward"))
    valid_r = valid.reshape(*valid.shape, *([1] * (reward.ndim - valid.ndim)))
    episode_return = torch.where(valid_r, reward, torch.zeros_like(reward)).sum(1, keepdim=True)  # [B, 1, ...]
    T = data.shape[1]
    data.set(group_id_key, slot_groups.to(data.device).unsqueeze(1).expand(num_slots, T).clone())
    traj = torch.arange(first_traj_id, first_traj_id + num_slots, device=data.device)
    data.set(("collector", "traj_ids"), traj.unsqueeze(1).expand(num_slots, T).clone())
    data.set(("collector", "mask"), valid)
    data.set(returns_key, episode_return.expand_as(reward).clone())
    return data


def flatten_trajectories(batch: TensorDictBase, *, mask_key: NestedKey = ("collector", "mask"),
                         done_key: NestedKey = ("next", "done")) -> TensorDictBase:
    """The valid steps of a padded ``[B, T]`` batch as a flat ``[M]`` one, trajectory after trajectory.

    ``done_key`` is set True at each trajectory's last valid step (also for trajectories cut at
    ``max_steps``), so consumers that split on done see whole trajectories: this is the bridge to
    TorchRL's ``MCAdvantage`` (``torchrl.objectives.llm``), a replay-buffer transform that needs
    completed trajectories, e.g.
    ``ReplayBuffer(..., transform=MCAdvantage(grpo_size=G, prompt_key="group_id", trajectory_return="sum"))``
    then ``rb.extend(flatten_trajectories(batch))``. ``("collector", "traj_ids")`` and ``group_id`` travel
    with the steps, so ``GRPOLoss(aggregation="trajectory_mean")`` still sees trajectories.

    Args:
        batch: ``[B, T]`` with ``mask_key`` ``[B, T]`` (as :func:`group_rollout` returns it).

    Returns:
        ``[M]`` with ``M = mask.sum()``; the input is not modified.
    """
    if batch.ndim != 2:
        raise ValueError(f"flatten_trajectories needs a padded [B, T] batch; got batch_size {tuple(batch.shape)}.")
    mask = batch.get(mask_key, None)
    if mask is None:
        raise KeyError(f"flatten_trajectories needs the validity mask {mask_key!r} (group_rollout writes it).")
    while mask.ndim > 2:
        mask = mask.squeeze(-1)
    mask = mask.bool()
    last = torch.zeros_like(mask)
    lengths = mask.sum(-1)
    rows = (lengths > 0).nonzero().squeeze(-1)
    last[rows, (mask.long().cumsum(-1)).argmax(-1)[rows]] = True  # first index reaching the count
    flat = batch[mask]  # row-major: trajectory after trajectory, in time order
    done = flat.get(done_key, None)
    end = last[mask]
    if done is None:
        done = end
    else:
        done = done.clone()
        end = end.reshape(*end.shape, *([1] * (done.ndim - end.ndim))).expand_as(done)
        done = done | end
    flat.set(done_key, done)
    return flat


class GroupRollout:
    """Iterable of group-rollout batches with fresh group ids (and so fresh start states) each time.

    ``num_groups = env.batch_size[0] // group_size``; iteration ``k`` uses group ids
    ``first_group_id + k * num_groups + [0, num_groups)``. The policy is used in place, so optimiser
    steps between iterations are seen by the next batch (like a single-process TorchRL collector).

    Args:
        env, policy: as for :func:`group_rollout`.

    Keyword Args:
        group_size, max_steps, reset_mode, episode_ids_kwarg, seed, exploration_type: as for
            :func:`group_rollout`.
        num_iters: number of batches to yield when iterated (``None``: endless).
        first_group_id: id of the first group.

    Attributes:
        env_steps: valid env steps collected so far (padding excluded).

    Examples:
        >>> from torchrl.envs import GymEnv, SerialEnv
        >>> env = SerialEnv(4, lambda: GymEnv("CartPole-v1"))
        >>> rollouts = GroupRollout(env, None, group_size=2, max_steps=20, num_iters=1)  # None: random actions
        >>> batch = next(iter(rollouts))
        >>> batch["group_id"][:, 0].tolist()
        [0, 0, 1, 1]
        >>> bool((batch["observation"][0, 0] == batch["observation"][1, 0]).all())
        True
    """

    def __init__(
        self,
        env: EnvBase,
        policy: TensorDictModuleBase | None,
        *,
        group_size: int,
        max_steps: int,
        num_iters: int | None = None,
        first_group_id: int = 0,
        reset_mode: ResetMode = "auto",
        episode_ids_kwarg: str = "episode_ids",
        seed: int = 0,
        exploration_type: ExplorationType = ExplorationType.RANDOM,
    ) -> None:
        if group_size < 1 or env.batch_size[0] % group_size:
            raise ValueError(
                f"env batch size {env.batch_size[0]} must be a positive multiple of group_size={group_size}."
            )
        self.env, self.policy = env, policy
        self.group_size, self.max_steps, self.num_iters = group_size, max_steps, num_iters
        self.num_groups = env.batch_size[0] // group_size
        self.next_group_id = first_group_id
        self.reset_mode, self.episode_ids_kwarg, self.seed = reset_mode, episode_ids_kwarg, seed
        self.exploration_type = exploration_type
        self.env_steps = 0
        self._next_traj_id = 0

    def rollout(self, exploration_type: ExplorationType | None = None) -> TensorDictBase:
        """One batch ``[B, T]`` of ``num_groups`` fresh groups (see :func:`group_rollout`)."""
        ids = torch.arange(self.next_group_id, self.next_group_id + self.num_groups)
        self.next_group_id += self.num_groups
        data = group_rollout(
            self.env,
            self.policy,
            ids,
            group_size=self.group_size,
            max_steps=self.max_steps,
            reset_mode=self.reset_mode,
            episode_ids_kwarg=self.episode_ids_kwarg,
            seed=self.seed,
            first_traj_id=self._next_traj_id,
            exploration_type=self.exploration_type if exploration_type is None else exploration_type,
        )
        self._next_traj_id += self.env.batch_size[0]
        self.env_steps += int(data.get(("collector", "mask")).sum())
        return data

    def __iter__(self) -> Iterator[TensorDictBase]:
        k = 0
        while self.num_iters is None or k < self.num_iters:
            yield self.rollout()
            k += 1
