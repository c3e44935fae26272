"""Group-relative advantages for GRPO: a pure batched function, a module and a replay-buffer transform.

GRPO (Shao et al. 2024, https://arxiv.org/abs/2402.03300) replaces the critic by the other rollouts
of the same start state: for G rollouts of one episode (a *group*) with returns R_1..R_G,

    A_i = (R_i - mean_G(R)) / (std_G(R) + eps)        (scale_rewards="group", the reference)

and every step of trajectory i gets A_i (docs/reference.md §8.3: population std, eps = 1e-8,
no per-step reward or discount). Nothing here is navigation-specific.

Three entry points, one formula:

- :func:`group_advantage` — ``returns [N]``, ``group_id [N]`` -> ``advantage [N]``, ``keep [N]``.
- :class:`GroupAdvantage` — a TensorDict module on a batch of whole trajectories, either the padded
  ``[N, T]`` layout (``("collector", "mask")`` marks valid steps, e.g. from
  :func:`etp_rl.collectors.group_rollout`) or the flat ``[M]`` layout delimited by
  ``("collector", "traj_ids")`` (``Collector(trajs_per_batch=..., traj_format="cat")``).
- :class:`GroupAdvantageTransform` — the same as a replay-buffer write transform (``rb.extend``).

Comparison with TorchRL's :class:`torchrl.objectives.llm.MCAdvantage` (0.15):

=========================  ===========================================  ==========================================
aspect                     ``GroupAdvantage`` (this file)               ``MCAdvantage(trajectory_return="sum")``
=========================  ===========================================  ==========================================
std                        population (ddof 0, reference); option       unbiased (ddof 1), fixed
                           ``unbiased_std=True``
denominator                ``std + eps`` (eps = 1e-8)                   ``std.clamp_min(1e-6)``
all-equal group            exactly 0 (shift by the group minimum, then  exactly 0 (same min-shift trick)
                           forced to 0 where max == min)
degenerate groups          ``drop_zero_std_groups`` drops groups whose  ``keep_return_bounds=(lo, hi)`` drops
                           returns are all equal                        groups by their *mean* return
scaling                    ``scale_rewards``: group | batch | none      group only
                           (TRL's names)
batching                   stateless: each call holds whole groups      stateful queues per ``prompt_key``; writes
                           (synchronised group rollouts); optional      a group once ``grpo_size`` trajectories
                           ``group_size`` check                         arrived (streaming, out-of-order collectors)
layouts                    padded ``[N, T]`` + mask, or flat + traj     flat only (splits on done); flattens
                           ids; output keeps the input layout           multi-dim storages
return                     sum of valid rewards, or a given return key  sum | max | mean of the rewards
=========================  ===========================================  ==========================================

With ``unbiased_std=True`` and ``eps`` negligible the two give the same numbers (tested).
"""

from __future__ import annotations

import logging
from typing import Literal, NamedTuple

import torch
from tensordict import NestedKey, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import Transform

__all__ = ["GroupAdvantage", "GroupAdvantageOutput", "GroupAdvantageTransform", "group_advantage"]

logger = logging.getLogger(__name__)

ScaleRewards = Literal["group", "batch", "none"]


class GroupAdvantageOutput(NamedTuple):
    """Result of :func:`group_advantage`; all tensors are ``[N]``."""

    advantage: torch.Tensor
    """Group-relative advantage per trajectory (0 for zero-variance groups)."""
    keep: torch.Tensor
    """bool; False for members of zero-variance groups when ``drop_zero_std_groups``, else all True."""
    zero_std: torch.Tensor
    """bool; True for members of groups whose returns are all equal (TRL's ``frac_reward_zero_std``)."""


def group_advantage(
    returns: torch.Tensor,
    group_id: torch.Tensor,
    *,
    scale_rewards: ScaleRewards = "group",
    drop_zero_std_groups: bool = False,
    unbiased_std: bool = False,
    eps: float = 1e-8,
    group_size: int | None = None,
) -> GroupAdvantageOutput:
    """Group-normalised advantages, vectorised over groups (no Python loop).

    Args:
        returns: ``[N]`` float, one return per trajectory.
        group_id: ``[N]`` integer id; trajectories with equal ids form a group (any order).

    Keyword Args:
        scale_rewards: ``"group"``: ``(R - mean_g) / (std_g + eps)`` (reference); ``"batch"``:
            ``(R - mean_g) / (std_batch + eps)``; ``"none"``: ``R - mean_g``. TRL: ``scale_rewards``.
        drop_zero_std_groups: mark all-equal groups in ``keep`` (DAPO dynamic sampling; the reference
            keeps them with A = 0).
        unbiased_std: ddof 1 instead of the reference's population std (ddof 0); TorchRL's
            ``MCAdvantage`` and TRL use ddof 1.
        eps: added to the std (reference 1e-8).
        group_size: if given, every group must have exactly this many members (a batch must hold
            whole groups); ``ValueError`` otherwise.

    Returns:
        :class:`GroupAdvantageOutput` ``(advantage, keep, zero_std)``, each ``[N]``.

    Examples:
        >>> out = group_advantage(torch.tensor([1.0, 3.0, 2.0, 2.0]), torch.tensor([0, 0, 1, 1]))
        >>> out.advantage
        tensor([-1.,  1.,  0.,  0.])
        >>> out.zero_std
        tensor([False, False,  True,  True])
    """
    if returns.ndim != 1 or group_id.shape != returns.shape:
        raise ValueError(
            f"group_advantage expects returns [N] and group_id [N]; got {tuple(returns.shape)} and "
            f"{tuple(group_id.shape)}."
        )
    if scale_rewards not in ("group", "batch", "none"):
        raise ValueError(f"scale_rewards must be 'group', 'batch' or 'none', got {scale_rewards!r}.")
    if group_id.is_floating_point() or group_id.is_complex():
        raise TypeError(
            f"group_id has dtype {group_id.dtype}; group ids must be integers (equal ids form a group, and float "
            "ids that differ by rounding would silently split a group). Convert them, e.g. group_id.long()."
        )
    if returns.is_floating_point() is False:
        returns = returns.float()
    bad = ~torch.isfinite(returns)
    if bool(bad.any()):
        raise ValueError(
            f"{int(bad.sum())} of {returns.numel()} returns are NaN or infinite (e.g. trajectory {int(bad.nonzero()[0])}); "
            "the group advantage of their whole group would be NaN. Check the rewards."
        )
    _, inv, counts = torch.unique(group_id, return_inverse=True, return_counts=True)
    if group_size is not None and bool((counts != group_size).any()):
        bad = torch.unique(group_id)[counts != group_size].tolist()[:10]
        raise ValueError(
            f"every group must hold group_size={group_size} trajectories; groups {bad} have "
            f"{counts[counts != group_size].tolist()[:10]}. Pass whole groups (or group_size=None)."
        )
    num_groups = counts.numel()
    g_min = returns.new_full((num_groups,), float("inf")).scatter_reduce(0, inv, returns, "amin")
    g_max = returns.new_full((num_groups,), float("-inf")).scatter_reduce(0, inv, returns, "amax")
    # Reduce the returns shifted by the group minimum: an all-equal group then has exactly
    # zero deviations (raw means leave a rounding residue that 1/eps would amplify).
    shifted = returns - g_min[inv]
    cnt = counts.to(returns.dtype)
    mean = returns.new_zeros(num_groups).index_add(0, inv, shifted) / cnt
    dev = shifted - mean[inv]  # [N] R - mean_g
    zero_std = (g_max == g_min)[inv]
    if scale_rewards == "group":
        ddof = 1 if unbiased_std else 0
        var = returns.new_zeros(num_groups).index_add(0, inv, dev * dev) / (cnt - ddof).clamp_min(1)
        adv = dev / (var.sqrt()[inv] + eps)
    elif scale_rewards == "batch":
        std = returns.std(correction=1 if unbiased_std else 0) if returns.numel() > 1 else returns.new_zeros(())
        adv = dev / (std + eps)
    else:
        adv = dev
    adv = torch.where(zero_std, torch.zeros_like(adv), adv)
    keep = ~zero_std if drop_zero_std_groups else torch.ones_like(zero_std)
    return GroupAdvantageOutput(adv, keep, zero_std)


class GroupAdvantage(TensorDictModuleBase):
    """Writes group-relative advantages into a batch of whole trajectories.

    Layouts (time is the last batch dim):

    - padded ``[N, T]`` (leading dims are flattened): row = trajectory, ``mask_key`` [N, T] marks
      valid steps (all valid when absent);
    - flat ``[M]``: trajectories delimited by ``traj_ids_key``.

    The trajectory return is read from ``returns_key`` at the trajectory's last valid step (works
    for a per-trajectory constant, e.g. ``group_rollout``'s ``"episode_return"``, and for a running
    sum such as TorchRL's ``RewardSum``), or, if that key is absent, summed from ``reward_key`` over
    the valid steps. The group id is read per trajectory from ``group_id_key`` (it must be constant
    within a trajectory). The advantage is broadcast to every step as ``[*batch, 1]`` (the shape
    TorchRL's ``ClipPPOLoss`` expects). With ``drop_zero_std_groups`` the members of all-equal groups
    are removed from the output. The input is not modified; a new TensorDict is returned.

    With ``reward_to_go=True`` (padded layout only) each step gets its own advantage, a
    group-relative reward-to-go: ``G_{i,t}`` = sum of trajectory i's valid rewards from step t on,
    normalised (``scale_rewards``) over the members of i's group still running at step t —
    :func:`group_advantage` with the pair (group, t) as the group. The baseline depends only on the
    group's start state and t, not on the action, so the gradient stays unbiased, and a step is no
    longer credited with the rewards before it: far lower variance on long dense-reward episodes
    (continuous control) than one return per trajectory. A step reached by a single member of its
    group gets 0. Groups are still dropped (``drop_zero_std_groups``) by their whole returns.

    Keyword Args:
        scale_rewards, drop_zero_std_groups, unbiased_std, eps, group_size: see :func:`group_advantage`.
        reward_to_go: per-step group-relative reward-to-go (above) instead of one advantage per
            trajectory (the reference). Needs per-step rewards at ``reward_key``.
        gamma: discount of the reward-to-go, ``G_{i,t} = sum_k gamma^k r_{i,t+k}`` (1 = undiscounted);
            only with ``reward_to_go``.
        group_id_key: default ``"group_id"``.
        returns_key: default ``"episode_return"``.
        reward_key: default ``("next", "reward")``.
        advantage_key: default ``"advantage"``.
        mask_key: default ``("collector", "mask")``.
        traj_ids_key: default ``("collector", "traj_ids")``.

    Attributes:
        frac_reward_zero_std: share of trajectories in all-equal groups at the last call (a 0-dim tensor).

    Examples:
        >>> from tensordict import TensorDict
        >>> td = TensorDict(group_id=torch.tensor([[0, 0], [0, 0], [1, 1], [1, 1]]),
        ...                 next=TensorDict(reward=torch.tensor([[0., 1.], [0., 0.], [1., 0.], [0., 1.]]
        ...                                               ).unsqueeze(-1), batch_size=[4, 2]),
        ...                 batch_size=[4, 2])
        >>> GroupAdvantage()(td)["advantage"].squeeze(-1)
        tensor([[ 1.,  1.],
                [-1., -1.],
                [ 0.,  0.],
                [ 0.,  0.]])
    """

    def __init__(
        self,
        *,
        scale_rewards: ScaleRewards = "group",
        drop_zero_std_groups: bool = False,
        unbiased_std: bool = False,
        eps: float = 1e-8,
        group_size: int | None = None,
        reward_to_go: bool = False,
        gamma: float = 1.0,
        group_id_key: NestedKey = "group_id",
        returns_key: NestedKey = "episode_return",
        reward_key: NestedKey = ("next", "reward"),
        advantage_key: NestedKey = "advantage",
        mask_key: NestedKey = ("collector", "mask"),
        traj_ids_key: NestedKey = ("collector", "traj_ids"),
    ) -> None:
        super().__init__()
        if scale_rewards not in ("group", "batch", "none"):
            raise ValueError(f"scale_rewards must be 'group', 'batch' or 'none', got {scale_rewards!r}.")
        self.scale_rewards = scale_rewards
        self.drop_zero_std_groups = drop_zero_std_groups
        self.unbiased_std = unbiased_std
        self.eps = eps
        self.group_size = group_size
        self.reward_to_go = reward_to_go
        if not 0.0 < gamma <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {gamma}.")
        if gamma != 1.0 and not reward_to_go:
            raise ValueError("gamma discounts the reward-to-go; it needs reward_to_go=True.")
        self.gamma = gamma
        self.group_id_key = group_id_key
        self.returns_key = returns_key
        self.reward_key = reward_key
        self.advantage_key = advantage_key
        self.mask_key = mask_key
        self.traj_ids_key = traj_ids_key
        self.in_keys = [group_id_key, reward_key]
        self.out_keys = [advantage_key]
        self.frac_reward_zero_std = torch.zeros(())

    @staticmethod
    def _per_step(td: TensorDictBase, key: NestedKey) -> torch.Tensor | None:
        """Value of ``key`` with the batch shape (a trailing singleton feature dim is dropped)."""
        value = td.get(key, None)
        if value is None:
            return None
        while value.ndim > td.ndim and value.shape[-1] == 1:
            value = value.squeeze(-1)
        if value.shape != td.batch_size:
            raise ValueError(f"{key!r} has shape {tuple(value.shape)}; expected the batch shape {tuple(td.batch_size)}.")
        return value

    def _trajectories(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Per-step trajectory index ``[*B]`` (-1 for invalid steps), returns ``[K]``, group ids ``[K]``."""
        gid = self._per_step(td, self.group_id_key)
        if gid is None:
            raise KeyError(
                f"GroupAdvantage needs the group id {self.group_id_key!r} in the batch "
                "(group_rollout writes it; or set group_id_key=...)."
            )
        ret = self._per_step(td, self.returns_key)
        reward = None if ret is not None else self._per_step(td, self.reward_key)
        if ret is None and reward is None:
            raise KeyError(f"GroupAdvantage needs {self.returns_key!r} or {self.reward_key!r} in the batch.")
        values = ret if ret is not None else reward
        if td.ndim >= 2:
            mask = self._per_step(td, self.mask_key)
            flat_shape = (-1, td.shape[-1])
            mask = torch.ones(td.shape, dtype=torch.bool, device=values.device) if mask is None else mask.bool()
            mask2, values2, gid2 = mask.reshape(flat_shape), values.reshape(flat_shape), gid.reshape(flat_shape)
            lengths = mask2.sum(-1)
            if bool((lengths == 0).any()):
                rows = (lengths == 0).nonzero().squeeze(-1).tolist()[:10]
                raise ValueError(f"trajectory rows {rows} have no valid step in {self.mask_key!r}.")
            last = (mask2.long().cumsum(-1)).argmax(-1)  # [K] first index reaching the count = last valid
            rows = torch.arange(mask2.shape[0], device=mask2.device)
            if ret is not None:
                returns = values2[rows, last]
            else:
                returns = torch.where(mask2, values2, torch.zeros_like(values2)).sum(-1)
            group = gid2[rows, last]
            if bool(((gid2 != group[:, None]) & mask2).any()):
                raise ValueError(f"{self.group_id_key!r} is not constant within a trajectory row.")
            traj_index = torch.where(mask2, rows[:, None], -1).reshape(td.shape)
            return traj_index, returns, group
        traj_ids = self._per_step(td, self.traj_ids_key)
        if traj_ids is None:
            raise KeyError(
                f"a flat [M] batch needs trajectory ids {self.traj_ids_key!r} (or pass the padded [N, T] layout)."
            )
        _, inv = torch.unique(traj_ids, return_inverse=True)
        num = int(inv.max()) + 1
        pos = torch.arange(inv.numel(), device=inv.device)
        last = pos.new_full((num,), -1).scatter_reduce(0, inv, pos, "amax")
        returns = values[last] if ret is not None else values.new_zeros(num).index_add(0, inv, values)
        group = gid[last]
        if bool((gid != group[inv]).any()):
            raise ValueError(f"{self.group_id_key!r} is not constant within a trajectory ({self.traj_ids_key!r}).")
        return inv, returns, group

    def _reward_to_go(self, td: TensorDictBase, group: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """Per-step group-relative reward-to-go ``[*B]`` (0 on invalid steps); padded layout only."""
        if td.ndim < 2:
            raise ValueError(
                "reward_to_go=True needs the padded [N, T] layout (time = last batch dim), as group_rollout "
                "returns it; a flat batch has no aligned time steps across a group's members."
            )
        reward = self._per_step(td, self.reward_key)
        if reward is None:
            raise KeyError(f"reward_to_go=True needs per-step rewards at {self.reward_key!r}.")
        reward = torch.where(valid, reward.float(), torch.zeros((), dtype=torch.float32, device=reward.device))
        if self.gamma == 1.0:
            to_go = reward.flip(-1).cumsum(-1).flip(-1)  # [*B]: sum of the rewards from t on
        else:  # G_t = sum_j gamma^(j - t) r_j over j >= t, as one matmul with a [T, T] upper-triangular matrix
            idx = torch.arange(td.shape[-1], device=reward.device)
            lag = (idx[None, :] - idx[:, None]).to(reward.dtype)
            discount = torch.where(lag >= 0, self.gamma**lag.clamp_min(0), torch.zeros((), dtype=reward.dtype))
            to_go = reward @ discount.T
        t = torch.arange(td.shape[-1], device=reward.device).expand(td.shape)
        _, cell = torch.unique(torch.stack([group[valid], t[valid]], -1), dim=0, return_inverse=True)
        out = group_advantage(to_go[valid], cell, scale_rewards=self.scale_rewards, unbiased_std=self.unbiased_std,
                              eps=self.eps)
        return torch.zeros_like(to_go).masked_scatter(valid, out.advantage)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Return a copy of ``tensordict`` with ``advantage_key`` ``[*batch, 1]`` (rows dropped if asked)."""
        traj_index, returns, group = self._trajectories(tensordict)
        out = group_advantage(
            returns.float(),
            group,
            scale_rewards=self.scale_rewards,
            drop_zero_std_groups=self.drop_zero_std_groups,
            unbiased_std=self.unbiased_std,
            eps=self.eps,
            group_size=self.group_size,
        )
        self.frac_reward_zero_std = out.zero_std.float().mean().detach()
        safe = traj_index.clamp_min(0)
        if self.reward_to_go:
            adv = self._reward_to_go(tensordict, group[safe], traj_index >= 0)
        else:
            adv = torch.where(traj_index >= 0, out.advantage[safe], torch.zeros((), dtype=out.advantage.dtype))
        td = tensordict.copy()
        td.set(self.advantage_key, adv.unsqueeze(-1))
        if self.drop_zero_std_groups and not bool(out.keep.all()):
            if td.ndim >= 2:
                keep_rows = out.keep.reshape(td.shape[:-1])
                td = td[keep_rows]
            else:
                td = td[out.keep[traj_index]]
        return td


class GroupAdvantageTransform(Transform):
    """:class:`GroupAdvantage` as a replay-buffer write transform (applied on ``rb.extend``).

    Unlike TorchRL's ``MCAdvantage`` it keeps no queue: every write must hold whole groups, as
    :func:`etp_rl.collectors.group_rollout` produces them. Reading from the buffer is the identity.

    Args:
        **kwargs: the keyword arguments of :class:`GroupAdvantage`.

    Examples:
        >>> from torchrl.data import LazyTensorStorage, ReplayBuffer
        >>> rb = ReplayBuffer(storage=LazyTensorStorage(1000), transform=GroupAdvantageTransform(group_size=8))
    """

    def __init__(self, **kwargs) -> None:
        super().__init__(in_keys=[], out_keys=[], in_keys_inv=[], out_keys_inv=[])
        self.module = GroupAdvantage(**kwargs)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return tensordict

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        return next_tensordict

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self.module(tensordict)

    @property
    def frac_reward_zero_std(self) -> torch.Tensor:
        return self.module.frac_reward_zero_std
