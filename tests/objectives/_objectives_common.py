"""Mock actors and data for the objectives tests, plus an independent plain-torch GRPO formula."""

from __future__ import annotations

import contextlib

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.modules import IndependentNormal, MaskedCategorical, ProbabilisticActor, TanhNormal

OBS, K, ACT = 5, 4, 2


def make_masked_actor(seed: int = 0) -> ProbabilisticActor:
    torch.manual_seed(seed)
    body = TensorDictModule(nn.Linear(OBS, K), in_keys=["obs"], out_keys=["logits"])
    return ProbabilisticActor(
        body, in_keys={"logits": "logits", "mask": "action_mask"}, out_keys=["action"],
        distribution_class=MaskedCategorical, return_log_prob=True,
    )


def make_categorical_actor(seed: int = 0) -> ProbabilisticActor:
    torch.manual_seed(seed)
    body = TensorDictModule(nn.Linear(OBS, K), in_keys=["obs"], out_keys=["logits"])
    return ProbabilisticActor(body, in_keys=["logits"], out_keys=["action"],
                              distribution_class=torch.distributions.Categorical, return_log_prob=True)


def make_continuous_actor(dist: str = "normal", seed: int = 0) -> ProbabilisticActor:
    torch.manual_seed(seed)
    body = TensorDictModule(nn.Sequential(nn.Linear(OBS, 2 * ACT), NormalParamExtractor()),
                            in_keys=["obs"], out_keys=["loc", "scale"])
    cls = {"normal": IndependentNormal, "tanh": TanhNormal}[dist]
    return ProbabilisticActor(body, in_keys=["loc", "scale"], out_keys=["action"], distribution_class=cls,
                              return_log_prob=True)


def make_padded_data(actor: ProbabilisticActor, N: int = 6, T: int = 5, *, pad: bool = True, seed: int = 1,
                     masked: bool = True) -> TensorDict:
    """[N, T] batch sampled from ``actor`` (stored log-probs), random advantages, ragged lengths.

    Padded steps get all-False action masks and garbage observations, as a padded collector batch would.
    """
    g = torch.Generator().manual_seed(seed)
    td = TensorDict(obs=torch.randn(N, T, OBS, generator=g), batch_size=[N, T])
    if masked:
        legal = torch.rand(N, T, K, generator=g) < 0.6
        legal[..., 0] |= ~legal.any(-1)
        td["action_mask"] = legal
    with torch.no_grad():
        td = actor(td)
        # move pi_old away from pi_theta so ratios differ from 1 and clipping engages on both sides
        td["action_log_prob"] = td["action_log_prob"] + 0.4 * torch.randn(N, T, generator=g)
    td["advantage"] = torch.randn(N, T, 1, generator=g)
    if pad:
        lengths = torch.randint(1, T + 1, (N,), generator=g)
        lengths[0] = T
        valid = torch.arange(T)[None] < lengths[:, None]
        td["collector", "mask"] = valid
        td["obs"] = torch.where(valid[..., None], td["obs"], torch.full_like(td["obs"], 1e4))
        if masked:
            td["action_mask"] = td["action_mask"] & valid[..., None]  # all-False rows on padding
    return td


def plain_grpo_loss(weight: torch.Tensor, bias: torch.Tensor, ref_weight: torch.Tensor, ref_bias: torch.Tensor,
                    data: TensorDictBase, *, eps_low: float, eps_high: float, beta: float, estimator: str,
                    aggregation: str, entropy_coeff: float) -> torch.Tensor:
    """The GRPO formula written out with plain torch and Python loops over steps (CleanRL style)."""
    N, T = data.shape
    valid = data.get(("collector", "mask"), torch.ones(N, T, dtype=torch.bool))
    legal = data.get("action_mask", torch.ones(N, T, K, dtype=torch.bool))
    per_step: dict[tuple[int, int], torch.Tensor] = {}
    for n in range(N):
        for t in range(T):
            if not valid[n, t]:
                continue
            x, leg, a = data["obs"][n, t], legal[n, t], int(data["action"][n, t])
            logp = torch.log_softmax((weight @ x + bias).masked_fill(~leg, float("-inf")), -1)
            with torch.no_grad():
                logq = torch.log_softmax((ref_weight @ x + ref_bias).masked_fill(~leg, float("-inf")), -1)
            ratio = torch.exp(logp[a] - data["action_log_prob"][n, t])
            A = data["advantage"][n, t, 0]
            pg = -torch.min(ratio * A, torch.clamp(ratio, 1 - eps_low, 1 + eps_high) * A)
            if estimator == "k3_taken":
                d = logq[a] - logp[a]
                kl = torch.exp(d) - d - 1
            else:
                kl = sum(logp[j].exp() * (logp[j] - logq[j]) for j in range(K) if leg[j])
            ent = -sum(logp[j].exp() * logp[j] for j in range(K) if leg[j])
            per_step[(n, t)] = pg + beta * kl - entropy_coeff * ent
    if aggregation == "step_mean":
        return torch.stack(list(per_step.values())).mean()
    if aggregation == "step_then_time":
        means = [torch.stack([v for (n, t), v in per_step.items() if t == tt]).mean()
                 for tt in range(T) if any(t == tt for (_, t) in per_step)]
        return torch.stack(means).mean()
    means = [torch.stack([v for (n, t), v in per_step.items() if n == nn_]).mean()
             for nn_ in range(N) if any(n == nn_ for (n, _) in per_step)]
    return torch.stack(means).mean()


@contextlib.contextmanager
def check_td_steady(td: TensorDictBase):
    """The input TensorDict is left unchanged (same keys, same values)."""
    before = td.clone()
    yield
    assert set(td.keys(True, True)) == set(before.keys(True, True))
    for key in before.keys(True, True):
        assert torch.equal(td.get(key), before.get(key)), key
