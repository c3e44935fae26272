"""TorchRL wrappers around ``ETPPlanner``: the logits module, the masked-categorical actor, ``freeze``.

Keys: the actor reads the contract's observation keys (``etp_rl.envs.contract``) and writes ``logits`` [*, N]
(temperature applied, ``-inf`` on illegal actions), ``action`` [*] int64 (node index, 0 = STOP) and
``action_log_prob`` [*] (torchrl 0.15's default name for ``return_log_prob=True``).

Dropout switches (docs/reference.md §8.1/§8.3, the paper's ablations):

- ``dropout_in_sampling``: when the planner is in train mode and a call is a *sampling* call (grad disabled and
  exploration type RANDOM or unset, i.e. inside a collector), dropout stays on if True (reference) and the
  call runs in eval mode if False. A planner in eval mode never uses dropout (evaluation, frozen reference).
- ``dropout_in_frozen`` (``PlannerConfig``/``freeze``): frozen parts follow train mode if True (reference),
  stay in eval if False.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch
from tensordict import TensorDictBase
from tensordict.nn import InteractionType, TensorDictModuleBase
from torchrl.envs.utils import ExplorationType, exploration_type
from torchrl.modules import MaskedCategorical, ProbabilisticActor

from etp_rl.envs.contract import (
    ACTION_MASK,
    ATTENTION_MASK,
    DEPTH_FEATS,
    GHOST_OBS,
    INPUT_IDS,
    NODE_MASK,
    PAIR_DIST,
    POS_FTS,
    RGB_FEATS,
    STEP_IDS,
    TASK_ID,
    VIEW_CAND,
)
from etp_rl.models.planner import PARTS, ETPPlanner
from etp_rl.models.precision import PrecisionPlanner

__all__ = ["LOGITS_KEY", "RFT_TRAINABLE", "PlannerPolicy", "freeze", "make_actor", "make_policy_module"]

LOGITS_KEY = "logits"
RFT_TRAINABLE = ("dpft", "refine", "sap_head")
"""The reference's RFT trainable set (docs/reference.md §8.3): DPFT (+ graph embeddings, sprel), refinement, SAP head."""

_IN_KEYS = [INPUT_IDS, ATTENTION_MASK, TASK_ID, RGB_FEATS, DEPTH_FEATS, VIEW_CAND, GHOST_OBS, POS_FTS, PAIR_DIST,
            STEP_IDS, NODE_MASK, ACTION_MASK]


class PlannerPolicy(TensorDictModuleBase):
    """TensorDict module: observation -> ``logits`` (``planner(obs) / temperature``).

    ``planner``: the network, or a ``PrecisionPlanner`` around it (then its calls run through the wrapper; the
    network is registered either way, so parameter names are the planner's own under ``planner.``).
    Reads the optional ``("instruction","text_embeds")`` too (see ``ETPPlanner``), so it is not listed in
    ``in_keys``.
    """

    def __init__(self, planner: ETPPlanner | PrecisionPlanner, temperature: float = 1.0,
                 dropout_in_sampling: bool | None = None):
        super().__init__()
        if temperature <= 0:
            raise ValueError(f"temperature must be > 0, got {temperature}")
        self.precision = planner if isinstance(planner, PrecisionPlanner) else None
        self.planner = planner.planner if self.precision is not None else planner
        self.temperature = float(temperature)
        self.dropout_in_sampling = (planner.cfg.dropout_in_sampling if dropout_in_sampling is None
                                    else dropout_in_sampling)
        self.in_keys = list(_IN_KEYS)
        self.out_keys = [LOGITS_KEY]

    @staticmethod
    def is_sampling_call() -> bool:
        """Grad disabled and exploration RANDOM / unset: the collector's sampling path."""
        return not torch.is_grad_enabled() and exploration_type() in (None, ExplorationType.RANDOM)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        p = self.planner
        switch = p.training and not self.dropout_in_sampling and self.is_sampling_call()
        if switch:
            p.eval()
        try:
            logits = (self.precision or p)(tensordict)
        finally:
            if switch:
                p.train()
        if self.temperature != 1.0:
            logits = logits / self.temperature
        tensordict.set(LOGITS_KEY, logits)
        return tensordict


def make_policy_module(planner: ETPPlanner | PrecisionPlanner, temperature: float = 1.0,
                       dropout_in_sampling: bool | None = None) -> PlannerPolicy:
    """The TensorDict module writing ``logits`` [*, N] (temperature applied, -inf on illegal actions)."""
    return PlannerPolicy(planner, temperature, dropout_in_sampling)


def make_actor(planner: ETPPlanner | PrecisionPlanner, temperature: float = 1.0,
               dropout_in_sampling: bool | None = None) -> ProbabilisticActor:
    """``ProbabilisticActor`` with ``MaskedCategorical`` (mask key ``action_mask``).

    Writes ``logits``, ``action`` and ``action_log_prob``. Deterministic exploration gives the argmax over legal
    actions. Examples:
        >>> from etp_rl.envs.contract import synthetic_observation
        >>> from etp_rl.models import ETPPlanner, PlannerConfig
        >>> actor = make_actor(ETPPlanner(PlannerConfig()))
        >>> sorted(actor(synthetic_observation(2)).keys())[:3]
        ['action', 'action_log_prob', 'action_mask']
    """
    module = make_policy_module(planner, temperature, dropout_in_sampling)
    return ProbabilisticActor(
        module,
        in_keys={"logits": LOGITS_KEY, "mask": ACTION_MASK},
        out_keys=["action"],
        distribution_class=MaskedCategorical,
        return_log_prob=True,
        default_interaction_type=InteractionType.RANDOM,
    )


def freeze(planner: ETPPlanner, trainable: Iterable[str] = RFT_TRAINABLE,
           dropout_in_frozen: bool | None = None) -> list[str]:
    """Make only the ``trainable`` parts (keys of ``PARTS``) require grad; returns the frozen part names.

    Frozen parts run under ``no_grad`` (no activations kept) and, if ``dropout_in_frozen`` is False, stay in
    eval mode when the planner is put in train mode. The MLM decoder is tied to the word embeddings, so it
    follows ``text``; ``mlm_head`` covers its transform and bias only.
    """
    trainable = tuple(trainable)
    unknown = sorted(set(trainable) - set(PARTS))
    if unknown:
        raise ValueError(f"freeze: unknown parts {unknown}; known: {sorted(PARTS)}")
    frozen = [p for p in PARTS if p not in trainable]
    for part, attr in PARTS.items():
        mod = getattr(planner, attr)
        for prm in mod.parameters():
            prm.requires_grad_(part in trainable)
    if dropout_in_frozen is not None:
        planner.dropout_in_frozen = dropout_in_frozen
    planner.frozen_parts = tuple(frozen)
    planner.train(planner.training)
    return frozen
