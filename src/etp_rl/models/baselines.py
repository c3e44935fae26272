"""Trivial reference policies over the observation contract: expert, stop at once, random legal, most forward.

They make "is the world a real problem?" measurable (issue: real R2R on MP3D graphs gives SR 0.00 / 0.05 / 0.18
for stop / random / most-forward). All write ``action`` [B] and obey ``action_mask``.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from etp_rl.envs.contract import ACTION_MASK, EXPERT_ACTION, POS_FTS

__all__ = ["BASELINES", "ExpertPolicy", "StopPolicy", "RandomLegalPolicy", "MostForwardPolicy", "make_baseline"]


class _Baseline(TensorDictModuleBase):
    in_keys = [ACTION_MASK]
    out_keys = ["action"]

    def __init__(self, seed: int = 0) -> None:
        super().__init__()
        self.gen = torch.Generator().manual_seed(seed)

    def choose(self, td: TensorDictBase) -> torch.Tensor:
        raise NotImplementedError

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        tensordict.set("action", self.choose(tensordict))
        return tensordict


class ExpertPolicy(_Baseline):
    """The env's expert label (``expert_action``)."""

    in_keys = [ACTION_MASK, EXPERT_ACTION]

    def choose(self, td: TensorDictBase) -> torch.Tensor:
        return td[EXPERT_ACTION].clone()


class StopPolicy(_Baseline):
    """STOP (node 0) at the first decision."""

    def choose(self, td: TensorDictBase) -> torch.Tensor:
        return torch.zeros(td[ACTION_MASK].shape[:-1], dtype=torch.long)


class RandomLegalPolicy(_Baseline):
    """Uniform over the legal actions (STOP and every ghost)."""

    def choose(self, td: TensorDictBase) -> torch.Tensor:
        m = td[ACTION_MASK]
        flat = m.reshape(-1, m.shape[-1]).float()
        return torch.multinomial(flat, 1, generator=self.gen).reshape(m.shape[:-1])


class MostForwardPolicy(_Baseline):
    """The legal ghost most aligned with the agent's heading (max cos of its relative heading); STOP if none."""

    in_keys = [ACTION_MASK, POS_FTS]

    def choose(self, td: TensorDictBase) -> torch.Tensor:
        m = td[ACTION_MASK].clone()
        m[..., 0] = False
        cos_h = td[POS_FTS][..., 1].masked_fill(~m, float("-inf"))
        a = cos_h.argmax(-1)
        return torch.where(m.any(-1), a, torch.zeros_like(a))


BASELINES = {"expert": ExpertPolicy, "stop": StopPolicy, "random": RandomLegalPolicy, "forward": MostForwardPolicy}


def make_baseline(name: str, seed: int = 0) -> _Baseline:
    if name not in BASELINES:
        raise ValueError(f"unknown baseline policy {name!r}; known: {sorted(BASELINES)}")
    return BASELINES[name](seed)
