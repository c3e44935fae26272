"""Behaviour cloning to the expert label at every visited step (DAgger SFT, docs/reference.md §7).

torchrl's ``BCLoss`` does not accept a discrete actor with integer expert labels, so this is
a small ``LossModule``: ``loss_bc = -mean log pi(expert_action)`` over valid steps; labels < 0 (the reference's
-100, "no ghost left") are ignored.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import ProbabilisticTensorDictSequential
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

__all__ = ["DAggerLoss"]


class DAggerLoss(LossModule):
    """Cross-entropy of the actor's distribution to ``expert_action``.

    Args:
        actor: a ``ProbabilisticActor`` (any discrete distribution with ``log_prob``).

    Keyword Args:
        mask_key: boolean validity key (``None``: every entry counts). Default ``("collector", "mask")`` when
            present in the data, else all entries.
    """

    @dataclass
    class _AcceptedKeys:
        """``expert_action``: integer label (< 0 ignored); ``action_mask``: legal actions (patched if all False)."""

        expert_action: NestedKey = "expert_action"
        action_mask: NestedKey = "action_mask"
        mask: NestedKey = ("collector", "mask")

    default_keys = _AcceptedKeys
    actor_network: ProbabilisticTensorDictSequential
    actor_network_params: TensorDictParams
    target_actor_network_params: TensorDictParams

    def __init__(self, actor: ProbabilisticTensorDictSequential) -> None:
        super().__init__()
        self.convert_to_functional(actor, "actor_network", create_target_params=False)

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        k = self.tensor_keys
        td = tensordict.copy()
        label = td.get(k.expert_action)
        valid = label >= 0
        if k.mask in td.keys(include_nested=True):
            valid = valid & td.get(k.mask)
        if k.action_mask in td.keys(include_nested=True):
            am = td.get(k.action_mask).clone()
            am[..., 0] |= ~am.any(-1)  # padded rows: keep the distribution finite
            td.set(k.action_mask, am)
        with self.actor_network_params.to_module(self.actor_network):
            dist = self.actor_network.get_dist(td)
        logp = dist.log_prob(label.clamp_min(0))
        n = valid.sum().clamp_min(1)
        loss = -(logp.masked_fill(~valid, 0.0)).sum() / n
        with torch.no_grad():
            pred = dist.logits.argmax(-1) if hasattr(dist, "logits") else None
            acc = ((pred == label) & valid).sum() / n if pred is not None else torch.tensor(float("nan"))
        return TensorDict(loss_bc=loss, accuracy=acc.detach(), num_labels=valid.sum().detach())
