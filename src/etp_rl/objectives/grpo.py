"""GRPOLoss: a generic, critic-free TorchRL ``LossModule`` on group-relative advantages.

TorchRL's own ``torchrl.objectives.llm.GRPOLoss`` is LLM-only (it needs an ``LLMWrapperBase`` and
token layouts, spec torchrl_0.15_notes §7); this one takes any ``ProbabilisticActor``
(``MaskedCategorical``, ``Categorical``, ``OneHotCategorical``, ``TanhNormal``, ``IndependentNormal``,
...). Advantages come from :mod:`etp_rl.objectives.group_advantage`.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Literal

import torch
import torch.distributions as D
from tensordict import NestedKey, TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import ProbabilisticTensorDictSequential, dispatch
from torch import nn
from torchrl.objectives import LossModule

__all__ = ["GRPOLoss"]

logger = logging.getLogger(__name__)

KLEstimator = Literal["k3_taken", "exact"]
Aggregation = Literal["step_then_time", "step_mean", "trajectory_mean"]


@contextlib.contextmanager
def _eval_mode(module: nn.Module) -> Iterator[None]:
    """Run ``module`` in eval mode and restore each submodule's own mode afterwards.

    Restoring per submodule matters: a policy may keep frozen parts in eval while the rest trains.
    """
    modes = [(m, m.training) for m in module.modules()]
    module.eval()
    try:
        yield
    finally:
        for m, mode in modes:
            m.training = mode


def _categorical_log_probs(dist: D.Distribution) -> torch.Tensor | None:
    """Normalised log-probabilities ``[..., K]`` of a categorical distribution, else None.

    ``torch.distributions.Categorical`` (and TorchRL's ``MaskedCategorical`` / ``OneHotCategorical``
    subclasses) store normalised logits; masked outcomes are ``-inf``.
    """
    if isinstance(dist, (D.Categorical, D.OneHotCategorical)):
        return dist.logits
    return None


class GRPOLoss(LossModule):
    r"""Group Relative Policy Optimization loss for any TorchRL ``ProbabilisticActor``.

    GRPO (Shao et al. 2024, https://arxiv.org/abs/2402.03300): a PPO-style clipped surrogate on
    group-relative advantages (no critic) with a KL penalty towards a frozen reference policy.
    For every valid step i with action a_i, stored (sampling-time) log-prob
    :math:`\log\pi_{old}(a_i)` and advantage :math:`A_i`:

    .. code-block:: text

        r_i     = exp(log pi_theta(a_i) - log pi_old(a_i))
        pg_i    = -min(r_i * A_i, clip(r_i, 1 - eps_low, 1 + eps_high) * A_i)
        kl_i    = exp(d_i) - d_i - 1,  d_i = log pi_ref(a_i) - log pi_theta(a_i)   ("k3_taken")
                | sum_a pi_theta(a) (log pi_theta(a) - log pi_ref(a))               ("exact")
        H_i     = entropy of pi_theta(. | s_i)
        loss    = sum_i w_i pg_i  +  beta * sum_i w_i kl_i  -  entropy_coeff * sum_i w_i H_i

    The weights :math:`w_i` (summing to 1 over the valid steps) set the aggregation:

    - ``"step_then_time"`` (reference, spec etpr1_reference §8.3): mean over the valid samples of
      each time step t, then mean over the time steps that have any: w_i = 1 / (n_t · T_active).
      Needs a time index: a ``[N, T]`` batch (time = last batch dim), or ``step_count`` on a flat one.
      The reference runs each of its G rollouts as its own batch and sums the G losses; to
      reproduce it exactly, call the loss on each rollout's slice and sum.
    - ``"step_mean"``: plain mean over the valid steps, w_i = 1 / M (TorchRL's ``token_mean``).
    - ``"trajectory_mean"``: mean over each trajectory's valid steps, then over trajectories,
      w_i = 1 / (len(traj_i) · N_traj) (original GRPO's 1/|o|; TorchRL's ``prompt_mean``). Rows of
      a ``[N, T]`` batch are the trajectories; a flat batch needs ``traj_ids``.

    Valid steps come from the loss mask (:attr:`loss_mask_key`, ``"auto"`` =
    ``("collector", "mask")`` or ``"shifted_valid"``); padded steps are dropped before the actor
    runs, so the all-False action-mask rows of padding never build a distribution. A valid step
    whose action mask has no legal action raises ``ValueError``.

    The frozen reference is a detached copy of the actor's parameters taken at construction (or of
    ``reference``), held as buffers: it is in ``state_dict`` and moves with ``.to()``, but not in
    ``parameters()``, so no optimiser updates it. It runs in eval mode (no dropout), as the
    reference implementation's. If the batch holds ``ref_log_prob`` the ``"k3_taken"`` estimator
    uses it instead of running the reference; ``"exact"`` always runs the reference (it needs the
    whole distribution).

    Args:
        actor_network: the policy, a ``ProbabilisticTensorDictSequential`` (e.g.
            ``ProbabilisticActor``) with ``get_dist``.
        reference: the reference policy: ``None`` = a copy of ``actor_network`` now; or a module with
            the same parameter structure, or a TensorDict of such parameters.

    Keyword Args:
        clip_epsilon: ε of the ratio clip, reference 0.2; a ``(low, high)`` pair clips
            asymmetrically (DAPO "clip-higher"). TorchRL: ``clip_epsilon``; TRL: ``epsilon``.
        clip_epsilon_high: upper ε when ``clip_epsilon`` is a float (``None`` = symmetric);
            TRL: ``epsilon_high``. Kept for parity with the flat Hydra config.
        kl_to_ref_coeff: β, reference 0.04 (spec §8 launch scripts); ``None`` disables the KL term
            and holds no reference. TorchRL: ``kl_to_ref_coeff``; TRL: ``beta``.
        kl_estimator: ``"k3_taken"`` (reference and TRL/TorchRL: k3 at the taken action) or
            ``"exact"`` (analytic KL(pi_theta || pi_ref): the full categorical sum over legal
            actions, or ``torch.distributions.kl_divergence`` where one is registered).
        aggregation: ``"step_then_time"`` (reference) | ``"step_mean"`` | ``"trajectory_mean"``.
        entropy_coeff: weight of the entropy bonus (0: ``loss_entropy`` is not returned; the
            ``entropy`` diagnostic always is). TorchRL: ``entropy_coeff``; TRL: ``entropy_coef``.

    Returns (forward):
        TensorDict of scalars: ``loss_objective``, ``loss_kl_to_ref`` (when ``kl_to_ref_coeff`` is
        not None), ``loss_entropy`` (when ``entropy_coeff != 0``) — their sum is the objective — and
        detached diagnostics over the valid steps: ``clip_fraction``, ``mean_ratio``, ``max_ratio``,
        ``ESS`` (normalised effective sample size of the ratios), ``kl_approx``
        (mean of log pi_old - log pi_theta), ``kl_to_ref`` (aggregated, unweighted by β), ``entropy``.

    Examples:
        >>> from tensordict.nn import TensorDictModule
        >>> from torchrl.modules import MaskedCategorical, ProbabilisticActor
        >>> torch.manual_seed(0)  # doctest: +ELLIPSIS
        <torch._C.Generator object at ...>
        >>> body = TensorDictModule(nn.Linear(4, 3), in_keys=["obs"], out_keys=["logits"])
        >>> actor = ProbabilisticActor(body, in_keys={"logits": "logits", "mask": "action_mask"},
        ...     distribution_class=MaskedCategorical, return_log_prob=True)
        >>> td = TensorDict(obs=torch.randn(8, 5, 4), action_mask=torch.ones(8, 5, 3, dtype=torch.bool),
        ...                 batch_size=[8, 5])
        >>> with torch.no_grad():
        ...     td = actor(td)  # collection: stored log-probs carry no graph
        >>> td["advantage"] = torch.randn(8, 5, 1)
        >>> loss = GRPOLoss(actor)
        >>> out = loss(td)
        >>> sorted(k for k in out.keys() if k.startswith("loss_"))
        ['loss_kl_to_ref', 'loss_objective']
        >>> sum(v for k, v in out.items() if k.startswith("loss_")).backward()
    """

    @dataclass
    class _AcceptedKeys:
        """Configurable tensordict keys (``loss.set_keys(name=key)``; ``None`` restores the default).

        Attributes:
            advantage: per-step advantage ``[*B]`` or ``[*B, 1]``. Defaults to ``"advantage"``.
            action: the taken action. Defaults to the actor's ``dist_sample_keys[0]``, else ``"action"``.
            sample_log_prob: log-prob at sampling time. Defaults to the actor's ``log_prob_keys[0]``,
                else ``"action_log_prob"``.
            ref_log_prob: optional precomputed reference log-prob of the taken action (used by
                ``"k3_taken"`` when present). Defaults to ``"ref_log_prob"``.
            action_mask: optional legal-action mask ``[*B, K]``, checked on valid steps. Defaults to
                ``"action_mask"``.
            traj_ids: trajectory ids for ``"trajectory_mean"`` on a flat batch. Defaults to
                ``("collector", "traj_ids")``.
            step_count: time index for ``"step_then_time"`` on a flat batch (TorchRL's
                ``StepCounter``). Defaults to ``"step_count"``.
        """

        advantage: NestedKey = "advantage"
        action: NestedKey = "action"
        sample_log_prob: NestedKey = "action_log_prob"
        ref_log_prob: NestedKey = "ref_log_prob"
        action_mask: NestedKey = "action_mask"
        traj_ids: NestedKey = ("collector", "traj_ids")
        step_count: NestedKey = "step_count"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    _schedulable_buffers = frozenset(
        {"clip_epsilon_low", "clip_epsilon_high", "kl_to_ref_coeff", "entropy_coeff"}
    )

    actor_network: ProbabilisticTensorDictSequential
    actor_network_params: TensorDictParams
    target_actor_network_params: TensorDictParams
    ref_actor_network_params: TensorDictParams | None

    def __init__(
        self,
        actor_network: ProbabilisticTensorDictSequential,
        reference: nn.Module | TensorDictBase | None = None,
        *,
        clip_epsilon: float | tuple[float, float] = 0.2,
        clip_epsilon_high: float | None = None,
        kl_to_ref_coeff: float | None = 0.04,
        kl_estimator: KLEstimator = "k3_taken",
        aggregation: Aggregation = "step_then_time",
        entropy_coeff: float = 0.0,
    ) -> None:
        if not hasattr(actor_network, "get_dist"):
            raise TypeError(
                f"GRPOLoss needs a probabilistic actor with get_dist (e.g. ProbabilisticActor); got "
                f"{type(actor_network).__name__}."
            )
        if kl_estimator not in ("k3_taken", "exact"):
            raise ValueError(f"kl_estimator must be 'k3_taken' or 'exact', got {kl_estimator!r}.")
        if aggregation not in ("step_then_time", "step_mean", "trajectory_mean"):
            raise ValueError(
                f"aggregation must be 'step_then_time', 'step_mean' or 'trajectory_mean', got {aggregation!r}."
            )
        if isinstance(clip_epsilon, (tuple, list)):
            if clip_epsilon_high is not None:
                raise ValueError("give the upper clip either in the clip_epsilon pair or as clip_epsilon_high, not both.")
            eps_low, eps_high = (float(e) for e in clip_epsilon)
        else:
            eps_low = float(clip_epsilon)
            eps_high = eps_low if clip_epsilon_high is None else float(clip_epsilon_high)
        if not (0.0 <= eps_low < 1.0 and eps_high >= 0.0):
            raise ValueError(f"clip_epsilon must satisfy 0 <= low < 1 and high >= 0; got ({eps_low}, {eps_high}).")
        if kl_to_ref_coeff is None and reference is not None:
            raise ValueError("a reference was given but kl_to_ref_coeff=None disables the KL term.")

        super().__init__()
        # Snapshot the reference before functionalisation (spec §8.3: copied at init, never updated).
        ref_params = None
        if kl_to_ref_coeff is not None:
            actor_params = TensorDict.from_module(actor_network)
            if reference is None:
                ref_params = actor_params
            else:
                ref_params = reference if isinstance(reference, TensorDictBase) else TensorDict.from_module(reference)
                ref_keys = set(ref_params.keys(True, True))
                own_keys = set(actor_params.keys(True, True))
                if ref_keys != own_keys:
                    raise ValueError(
                        "reference must have the actor's parameter structure; missing "
                        f"{sorted(map(str, own_keys - ref_keys))[:5]}, extra {sorted(map(str, ref_keys - own_keys))[:5]}."
                    )
                for key in own_keys:
                    if ref_params.get(key).shape != actor_params.get(key).shape:
                        raise ValueError(
                            f"reference parameter {key!r} has shape {tuple(ref_params.get(key).shape)}, "
                            f"the actor's {tuple(actor_params.get(key).shape)}."
                        )
            ref_params = TensorDictParams(ref_params.detach().clone(), no_convert=True)
        self.convert_to_functional(actor_network, "actor_network", create_target_params=False)
        self.ref_actor_network_params = ref_params

        device = next(iter(self.actor_network_params.values(True, True))).device
        self.register_buffer("clip_epsilon_low", torch.tensor(eps_low, device=device))
        self.register_buffer("clip_epsilon_high", torch.tensor(eps_high, device=device))
        self.register_coeff_buffer("kl_to_ref_coeff", kl_to_ref_coeff, device=device)
        self.register_coeff_buffer("entropy_coeff", entropy_coeff, device=device)
        self.kl_estimator = kl_estimator
        self.aggregation = aggregation
        self.samples_mc_entropy = 1
        self._in_keys = None
        try:
            self.set_keys(
                action=actor_network.dist_sample_keys[0], sample_log_prob=actor_network.log_prob_keys[0]
            )
        except (AttributeError, IndexError):
            pass

    # ------------------------------------------------------------------ keys
    def _forward_value_estimator_keys(self, **kwargs) -> None:
        self._in_keys = None  # no value estimator; just refresh in_keys

    @property
    def in_keys(self) -> list[NestedKey]:
        if self._in_keys is None:
            keys = list(self.actor_network.in_keys)
            for key in (self.tensor_keys.action, self.tensor_keys.sample_log_prob, self.tensor_keys.advantage):
                if key not in keys:
                    keys.append(key)
            self._in_keys = keys
        return self._in_keys

    @property
    def out_keys(self) -> list[str]:
        keys = ["loss_objective"]
        if self.kl_to_ref_coeff is not None:
            keys += ["loss_kl_to_ref", "kl_to_ref"]
        if bool(self.entropy_coeff != 0):
            keys.append("loss_entropy")
        return keys + ["clip_fraction", "mean_ratio", "max_ratio", "ESS", "kl_approx", "entropy"]

    @property
    def clip_epsilon(self) -> float | tuple[float, float]:
        """ε (float) when symmetric, else the ``(low, high)`` pair; assigning a float sets both."""
        low, high = float(self.clip_epsilon_low), float(self.clip_epsilon_high)
        return low if low == high else (low, high)

    @clip_epsilon.setter
    def clip_epsilon(self, value: float | tuple[float, float]) -> None:
        low, high = value if isinstance(value, (tuple, list)) else (value, value)
        self.clip_epsilon_low.fill_(low)
        self.clip_epsilon_high.fill_(high)

    # ------------------------------------------------------------- helpers
    @staticmethod
    def _to_batch_shape(value: torch.Tensor, shape: torch.Size, name: str) -> torch.Tensor:
        """Bring a per-step value to the batch shape: drop a trailing ``1`` or sum event dims."""
        if value.shape == shape:
            return value
        if value.shape[: len(shape)] == shape:
            return value.reshape(*shape, -1).sum(-1)
        raise ValueError(
            f"{name} has shape {tuple(value.shape)}, which does not start with the batch shape {tuple(shape)}. "
            "Per-step values must be [*B] or [*B, ...]."
        )

    def _valid_mask(self, tensordict: TensorDictBase) -> torch.Tensor | None:
        """``[*B]`` bool validity from the loss mask key(s) (AND-ed), or None when absent."""
        mask = None
        for key in self._loss_mask_keys():
            m = tensordict.get(key, None)
            if m is None:
                continue
            while m.ndim > tensordict.ndim and m.shape[-1] == 1:  # [N, T, 1] -> [N, T]
                m = m.squeeze(-1)
            m = m.bool().expand(tensordict.shape)
            mask = m if mask is None else mask & m
        return mask

    def _log_prob(
        self, tensordict: TensorDictBase, params: TensorDictParams
    ) -> tuple[torch.Tensor, D.Distribution]:
        """Log-prob of the stored action ``[*B]`` and the distribution, under ``params``."""
        with params.to_module(self.actor_network):
            dist = self.actor_network.get_dist(tensordict)
        action = tensordict.get(self.tensor_keys.action)
        if action.requires_grad:
            raise RuntimeError(f"the stored action {self.tensor_keys.action!r} requires grad; detach it.")
        log_prob = self._to_batch_shape(dist.log_prob(action), tensordict.shape, "the actor's log_prob")
        return log_prob, dist

    def _entropy(self, dist: D.Distribution, shape: torch.Size) -> torch.Tensor:
        """Analytic entropy ``[*B]`` where available, else a Monte-Carlo estimate (-log p of a sample)."""
        try:
            ent = dist.entropy()
        except NotImplementedError:
            sample = dist.rsample() if getattr(dist, "has_rsample", False) else dist.sample()
            ent = -dist.log_prob(sample)
        return self._to_batch_shape(ent, shape, "the entropy")

    def _exact_kl(self, dist: D.Distribution, ref_dist: D.Distribution, shape: torch.Size) -> torch.Tensor:
        """KL(pi_theta || pi_ref) ``[*B]``; categorical: sum over legal actions, NaN-free with masks."""
        logp = _categorical_log_probs(dist)
        if logp is not None:
            logq = _categorical_log_probs(ref_dist)
            p = logp.exp()
            legal = p > 0  # masked outcomes: logp = -inf, p = 0; keep -inf - -inf out of the graph
            diff = torch.where(legal, logp - logq, torch.zeros_like(logp))
            return (p * diff).sum(-1)
        try:
            kl = D.kl_divergence(dist, ref_dist)
        except NotImplementedError as err:
            raise NotImplementedError(
                f"kl_estimator='exact' needs an analytic KL for {type(dist).__name__}, and "
                "torch.distributions.kl has none registered; use kl_estimator='k3_taken'."
            ) from err
        return self._to_batch_shape(kl, shape, "the exact KL")

    def _check_action_mask(self, tensordict: TensorDictBase) -> None:
        mask = tensordict.get(self.tensor_keys.action_mask, None)
        if mask is None or mask.dtype != torch.bool or mask.ndim <= tensordict.ndim:
            return
        if not bool(mask.any(-1).all()):
            raise ValueError(
                f"a valid step has an all-False {self.tensor_keys.action_mask!r} row (no legal action). Mark padded "
                "steps invalid in the loss mask (loss_mask_key, default ('collector', 'mask')), or give every real "
                "state at least one legal action."
            )

    def _aggregation_weights(
        self, tensordict: TensorDictBase, time_index: torch.Tensor | None, row_index: torch.Tensor | None
    ) -> torch.Tensor | None:
        """Per-step weights ``[M]`` summing to 1 (None = plain mean). Override for another reduction."""
        if self.aggregation == "step_mean":
            return None
        if self.aggregation == "step_then_time":
            index = time_index
            if index is None:
                sc = tensordict.get(self.tensor_keys.step_count, None)
                if sc is None:
                    raise ValueError(
                        "aggregation='step_then_time' needs a time index: pass a [N, T] batch (time = last dim) or "
                        f"a flat batch with {self.tensor_keys.step_count!r} (StepCounter), or use 'step_mean'."
                    )
                index = self._to_batch_shape(sc, tensordict.shape, "step_count").long()
        else:  # trajectory_mean
            index = row_index
            if index is None:
                ids = tensordict.get(self.tensor_keys.traj_ids, None)
                if ids is None:
                    raise ValueError(
                        "aggregation='trajectory_mean' needs trajectories: pass a [N, T] batch (rows) or a flat "
                        f"batch with {self.tensor_keys.traj_ids!r}, or use 'step_mean'."
                    )
                index = self._to_batch_shape(ids, tensordict.shape, "traj_ids")
            _, index = torch.unique(index.reshape(-1), return_inverse=True)
        index = index.reshape(-1)
        counts = torch.bincount(index)
        num_active = (counts > 0).sum()
        return 1.0 / (counts[index] * num_active).to(torch.get_default_dtype())

    @staticmethod
    def _aggregate(value: torch.Tensor, weights: torch.Tensor | None) -> torch.Tensor:
        value = value.reshape(-1)
        return value.mean() if weights is None else (value * weights).sum()

    def _compute_policy_objective(self, log_weight: torch.Tensor, advantage: torch.Tensor) -> torch.Tensor:
        """Per-step PPO-clip loss ``-min(r A, clip(r) A)`` ``[M]``; override for variants (e.g. CISPO)."""
        lo, hi = (-self.clip_epsilon_low).log1p(), self.clip_epsilon_high.log1p()
        gain1 = log_weight.exp() * advantage
        gain2 = log_weight.clamp(lo, hi).exp() * advantage
        return -torch.minimum(gain1, gain2)

    # -------------------------------------------------------------- forward
    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Compute the GRPO loss terms; ``tensordict`` is not modified."""
        td = tensordict.copy()
        shape = td.shape
        time_index = row_index = None
        if td.ndim >= 2:  # [*, T]: rows are trajectories, the last dim is time
            T = shape[-1]
            time_index = torch.arange(T, device=td.device).expand(shape)
            rows = shape[:-1].numel()
            row_index = torch.arange(rows, device=td.device).reshape(*shape[:-1], 1).expand(shape)
        valid = self._valid_mask(td)
        if valid is not None and not bool(valid.all()):
            if not bool(valid.any()):
                raise ValueError("the loss mask marks no valid step in this batch.")
            td = td[valid]  # [M]: padded steps never reach the actor
            if time_index is not None:
                time_index, row_index = time_index[valid], row_index[valid]
        elif td.ndim >= 2:
            td = td.reshape(-1)
            time_index, row_index = time_index.reshape(-1), row_index.reshape(-1)
        shape = td.shape
        self._check_action_mask(td)
        weights = self._aggregation_weights(td, time_index, row_index)
        keys = self.tensor_keys

        advantage = td.get(keys.advantage, None)
        if advantage is None:
            raise KeyError(
                f"no advantage at {keys.advantage!r}: compute it first, e.g. with "
                "etp_rl.objectives.GroupAdvantage (group-relative returns)."
            )
        advantage = self._to_batch_shape(advantage, shape, f"advantage {keys.advantage!r}")
        prev_log_prob = td.get(keys.sample_log_prob, None)
        if prev_log_prob is None:
            raise KeyError(f"no sampling-time log-prob at {keys.sample_log_prob!r} (actor return_log_prob=True).")
        if prev_log_prob.requires_grad:
            raise RuntimeError(f"the stored log-prob {keys.sample_log_prob!r} requires grad; detach it.")
        prev_log_prob = self._to_batch_shape(prev_log_prob, shape, f"{keys.sample_log_prob!r}")

        log_prob, dist = self._log_prob(td, self.actor_network_params)
        log_weight = log_prob - prev_log_prob  # [M]
        pg = self._compute_policy_objective(log_weight, advantage)
        out = {"loss_objective": self._aggregate(pg, weights)}

        if self.kl_to_ref_coeff is not None:
            ref_dist = None
            ref_log_prob = td.get(keys.ref_log_prob, None) if self.kl_estimator == "k3_taken" else None
            if ref_log_prob is None:
                with torch.no_grad(), _eval_mode(self.actor_network):
                    ref_lp, ref_dist = self._log_prob(td, self.ref_actor_network_params)
                ref_log_prob = ref_lp
            else:
                ref_log_prob = self._to_batch_shape(ref_log_prob, shape, f"{keys.ref_log_prob!r}")
            if self.kl_estimator == "k3_taken":
                # ref quirk, spec §8.3: k3 only at the taken action
                delta = ref_log_prob.detach() - log_prob
                kl = delta.exp() - delta - 1
            else:
                kl = self._exact_kl(dist, ref_dist, shape)
            kl_agg = self._aggregate(kl, weights)
            out["loss_kl_to_ref"] = self.kl_to_ref_coeff * kl_agg
            out["kl_to_ref"] = kl_agg.detach()

        use_entropy = bool(self.entropy_coeff != 0)
        with contextlib.nullcontext() if use_entropy else torch.no_grad():
            entropy = self._aggregate(self._entropy(dist, shape), weights)
        if use_entropy:
            out["loss_entropy"] = -self.entropy_coeff * entropy

        with torch.no_grad():
            lw = log_weight.detach()
            lo, hi = (-self.clip_epsilon_low).log1p(), self.clip_epsilon_high.log1p()
            ratio = lw.exp()
            out["clip_fraction"] = ((lw < lo) | (lw > hi)).float().mean()
            out["mean_ratio"] = ratio.mean()
            out["max_ratio"] = ratio.max()
            out["ESS"] = (2 * lw.logsumexp(0) - (2 * lw).logsumexp(0)).exp() / lw.numel()
            out["kl_approx"] = (-lw).mean()
            out["entropy"] = entropy.detach()
        return TensorDict(out, batch_size=[])
