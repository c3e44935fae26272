"""GRPOLoss: a generic, critic-free TorchRL ``LossModule`` on group-relative advantages.

TorchRL's own ``torchrl.objectives.llm.GRPOLoss`` is LLM-only (it needs an ``LLMWrapperBase`` and
token layouts); this one takes any ``ProbabilisticActor`` (``MaskedCategorical``, ``Categorical``,
``OneHotCategorical``, ``TanhNormal``, ``IndependentNormal``, composite multi-head distributions,
...) and keeps the LLM loss's option names where they make sense for a generic actor. Advantages come
from :mod:`etp_rl.objectives.group_advantage`. Variants: :class:`DAPOLoss` and :class:`CISPOLoss`.
Guide: docs/grpo.md.
"""

from __future__ import annotations

import contextlib
import difflib
import logging
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Literal

import torch
import torch.distributions as D
from tensordict import NestedKey, TensorDict, TensorDictBase, TensorDictParams, is_tensor_collection
from tensordict.nn import CompositeDistribution, ProbabilisticTensorDictSequential, dispatch
from torch import nn
from torchrl.modules.distributions.utils import composite_entropy, has_analytic_entropy, sample_and_log_prob
from torchrl.objectives import LossModule

__all__ = ["DAPO", "CISPOLoss", "DAPOLoss", "GRPOLoss"]

logger = logging.getLogger(__name__)

KLEstimator = Literal["k3_taken", "exact"]
Aggregation = Literal["step_mean", "trajectory_mean", "step_then_time", "none"]
Reduction = Literal["mean", "sum", "none"]
AGGREGATIONS = ("step_mean", "trajectory_mean", "step_then_time", "none")
REDUCTIONS = ("mean", "sum", "none")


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


def _sum_event_dims(value: torch.Tensor | TensorDictBase, shape: torch.Size, name: str) -> torch.Tensor:
    """A per-step log-prob / entropy / KL brought to the batch shape ``shape``.

    Event dims are summed (log-probs of independent action dims add up); a composite
    distribution's TensorDict of per-head values is summed over the heads.
    """
    if is_tensor_collection(value):
        value = sum(_sum_event_dims(v, shape, f"{name} of head {k!r}") for k, v in value.items(True, True))
    if value.shape == shape:
        return value
    if value.shape[: len(shape)] == shape:
        return value.reshape(*shape, -1).sum(-1)
    raise ValueError(
        f"{name} has shape {tuple(value.shape)}, which does not start with the batch shape {tuple(shape)}. "
        "Per-step values must be [*B] or [*B, ...]."
    )


def _per_step_scalar(value: torch.Tensor, shape: torch.Size, name: str, fix: str) -> torch.Tensor:
    """A per-step scalar (advantage, step index, id) as ``[*B]``: accepts ``[*B]`` or ``[*B, 1]``, else raises."""
    if value.shape == shape:
        return value
    if value.shape == (*shape, 1):
        return value.squeeze(-1)
    raise ValueError(
        f"{name} has shape {tuple(value.shape)}; expected {tuple(shape)} or {(*tuple(shape), 1)} (one value per "
        f"step of the batch {tuple(shape)}). {fix}"
    )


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
                  [ + kl_to_inference_coeff * sum_i w_i k3(log pi_old(a_i) - log pi_theta(a_i)) ]

    The weights :math:`w_i` (summing to 1 over the valid steps) set the aggregation. With
    trajectories of different lengths they weight the tails differently:

    - ``"step_mean"`` (default): plain mean over the valid steps, w_i = 1 / M (TorchRL's
      ``token_mean``). Every step counts the same: a long trajectory weighs in proportion to its
      length; a time step reached by few trajectories weighs as little as those few steps.
    - ``"trajectory_mean"``: mean over each trajectory's valid steps, then over trajectories,
      w_i = 1 / (len(traj_i) · N_traj) (original GRPO's 1/|o|; TorchRL's ``prompt_mean``). Every
      trajectory counts the same; the steps of a long one weigh less each. Rows of a ``[N, T]``
      batch are the trajectories; a flat batch needs ``traj_ids``.
    - ``"step_then_time"`` (the ETP-R1 reference): mean over the valid samples of each time step t,
      then mean over the time steps that have any: w_i = 1 / (n_t · T_active). Every *time step*
      counts the same, so the last steps of the few longest trajectories get the largest weights
      (a step alone at its t weighs as much as all N steps at t = 0). Needs a time index: a
      ``[N, T]`` batch (time = last batch dim), or ``step_count`` on a flat one.
    - ``"none"``: no aggregation; every ``loss_*`` term is returned per step in the input's batch
      shape, 0 on invalid (and trust-region-masked) steps, for a custom reduction.

    ``reduction`` (TorchRL's): ``"mean"`` (default) is the weighted mean above; ``"sum"`` multiplies
    it by the number of units the aggregation averages over (steps, trajectories or time steps), so
    ``step_mean`` + ``"sum"`` sums the steps and ``trajectory_mean`` + ``"sum"`` sums the
    per-trajectory means (the reference's sum over its G rollouts); ``"none"`` acts as
    ``aggregation="none"``. Diagnostics are always scalars.

    ``kl_mask_threshold`` (TorchRL's KL-Mask, a per-step trust region): steps with
    ``0.5 * (log pi_theta(a) - log pi_old(a))^2 > kl_mask_threshold`` are left out of every loss
    term (the weights are renormalised over the kept steps); ``kl_mask_fraction`` reports the share
    left out.

    Valid steps come from the loss mask (:attr:`loss_mask_key`, ``"auto"`` =
    ``("collector", "mask")`` or ``"shifted_valid"``); padded steps are dropped before the actor
    runs, so the all-False action-mask rows of padding never build a distribution. A valid step
    whose action mask has no legal action raises ``ValueError``.

    The frozen reference is a detached copy of the actor's parameters taken at construction (or of
    ``reference``), held as buffers: it is in ``state_dict`` and moves with ``.to()``, but not in
    ``parameters()``, so no optimiser updates it. It runs in eval mode (no dropout), as the
    reference implementation's. If the batch holds ``ref_log_prob`` the ``"k3_taken"`` estimator
    uses it instead of running the reference: call :meth:`compute_ref_log_prob` once per collected
    batch, before the update epochs (the cheap path). ``"exact"`` always runs the reference (it
    needs the whole distribution).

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
        kl_to_ref_coeff: β, reference 0.04; ``None`` disables the KL term and holds no reference
            (it cannot be switched on later: build with ``0.0`` to schedule β from zero).
            TorchRL: ``kl_to_ref_coeff``; TRL: ``beta``.
        kl_estimator: ``"k3_taken"`` (reference and TRL/TorchRL: k3 at the taken action) or
            ``"exact"`` (analytic KL(pi_theta || pi_ref): the full categorical sum over legal
            actions, or ``torch.distributions.kl_divergence`` where one is registered).
        aggregation: ``"step_mean"`` | ``"trajectory_mean"`` | ``"step_then_time"`` | ``"none"``.
        entropy_coeff: weight of the entropy bonus (0: ``loss_entropy`` is not returned; the
            ``entropy`` diagnostic always is). TorchRL: ``entropy_coeff``; TRL: ``entropy_coef``.
        samples_mc_entropy: samples of the Monte-Carlo entropy estimate for distributions without an
            analytic entropy (e.g. ``TanhNormal``). TorchRL: ``samples_mc_entropy``.
        kl_mask_threshold: per-step trust region (see above); ``None`` = off. TorchRL's name.
        kl_to_inference_coeff: weight of a k3 KL between the current policy and the sampling policy
            (``sample_log_prob``), a soft trust region; ``None`` = off. TorchRL's name.
        reduction: ``"mean"`` | ``"sum"`` | ``"none"`` (see above); ``None`` = ``"mean"``.

    Returns (forward):
        TensorDict of scalars: ``loss_objective``, ``loss_kl_to_ref`` (when ``kl_to_ref_coeff`` is
        not None), ``loss_kl_to_inference`` (when ``kl_to_inference_coeff`` is not None),
        ``loss_entropy`` (when ``entropy_coeff != 0``) — their sum is the objective — and detached
        diagnostics over the valid steps: ``clip_fraction``, ``mean_ratio``, ``max_ratio``, ``ESS``
        (normalised effective sample size of the ratios), ``kl_approx`` (mean of log pi_old - log
        pi_theta), ``kl_to_ref`` / ``kl_to_inference`` (aggregated, without the coefficient),
        ``entropy``, ``composite_entropy`` (per head, composite distributions),
        ``kl_mask_fraction`` (with ``kl_mask_threshold``).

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
        >>> td = loss.compute_ref_log_prob(td)  # once per batch: no reference forward in the epochs
        >>> out = loss(td)
        >>> sorted(k for k in out.keys() if k.startswith("loss_"))
        ['loss_kl_to_ref', 'loss_objective']
        >>> sum(v for k, v in out.items() if k.startswith("loss_")).backward()
    """

    @dataclass
    class _AcceptedKeys:
        """Configurable tensordict keys (``loss.set_keys(name=key)``; ``None`` restores the default).

        Attributes:
            advantage: per-step advantage ``[*B]`` or ``[*B, 1]``, floating point. Defaults to
                ``"advantage"``.
            action: the taken action. Defaults to the actor's ``dist_sample_keys[0]`` (all of them for
                a composite distribution), else ``"action"``.
            sample_log_prob: log-prob at sampling time. Defaults to the actor's ``log_prob_keys[0]``
                (all of them, summed, for a composite distribution), else ``"action_log_prob"``.
            ref_log_prob: optional precomputed reference log-prob of the taken action (used by
                ``"k3_taken"`` when present; :meth:`compute_ref_log_prob` writes it). Defaults to
                ``"ref_log_prob"``.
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
        {"clip_epsilon_low", "clip_epsilon_high", "kl_to_ref_coeff", "kl_to_inference_coeff", "entropy_coeff"}
    )
    _optional_coeffs = ("kl_to_ref_coeff", "kl_to_inference_coeff")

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
        aggregation: Aggregation = "step_mean",
        entropy_coeff: float = 0.0,
        samples_mc_entropy: int = 1,
        kl_mask_threshold: float | None = None,
        kl_to_inference_coeff: float | None = None,
        reduction: Reduction | None = None,
    ) -> None:
        if not hasattr(actor_network, "get_dist"):
            raise TypeError(
                f"GRPOLoss needs a probabilistic actor with get_dist (e.g. ProbabilisticActor); got "
                f"{type(actor_network).__name__}."
            )
        if kl_estimator not in ("k3_taken", "exact"):
            raise ValueError(f"kl_estimator must be 'k3_taken' or 'exact', got {kl_estimator!r}.")
        if aggregation not in AGGREGATIONS:
            raise ValueError(f"aggregation must be one of {', '.join(map(repr, AGGREGATIONS))}; got {aggregation!r}.")
        reduction = "mean" if reduction is None else reduction
        if reduction not in REDUCTIONS:
            raise ValueError(f"reduction must be one of {', '.join(map(repr, REDUCTIONS))} or None; got {reduction!r}.")
        if int(samples_mc_entropy) < 1:
            raise ValueError(f"samples_mc_entropy must be >= 1, got {samples_mc_entropy}.")
        if kl_mask_threshold is not None and not float(kl_mask_threshold) > 0:
            raise ValueError(f"kl_mask_threshold must be > 0 or None, got {kl_mask_threshold}.")
        if isinstance(clip_epsilon, (tuple, list)):
            if clip_epsilon_high is not None:
                raise ValueError("give the upper clip either in the clip_epsilon pair or as clip_epsilon_high, not both.")
            eps_low, eps_high = (float(e) for e in clip_epsilon)
        else:
            eps_low = float(clip_epsilon)
            eps_high = eps_low if clip_epsilon_high is None else float(clip_epsilon_high)
        if not (0.0 <= eps_low <= 1.0 and eps_high >= 0.0):
            raise ValueError(f"clip_epsilon must satisfy 0 <= low <= 1 and high >= 0; got ({eps_low}, {eps_high}).")
        if kl_to_ref_coeff is None and reference is not None:
            raise ValueError("a reference was given but kl_to_ref_coeff=None disables the KL term.")

        super().__init__()
        # Snapshot the reference before functionalisation (copied at init, never updated).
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
        self.register_coeff_buffer("kl_to_inference_coeff", kl_to_inference_coeff, device=device)
        self.register_coeff_buffer("entropy_coeff", entropy_coeff, device=device)
        self.kl_estimator = kl_estimator
        self.aggregation = aggregation
        self.reduction = reduction
        self.samples_mc_entropy = int(samples_mc_entropy)
        self.kl_mask_threshold = None if kl_mask_threshold is None else float(kl_mask_threshold)
        self._in_keys = None
        sample_keys = list(getattr(actor_network, "dist_sample_keys", None) or [])
        lp_keys = list(getattr(actor_network, "log_prob_keys", None) or [])
        if sample_keys and lp_keys:
            composite = len(sample_keys) > 1
            self.set_keys(action=sample_keys if composite else sample_keys[0],
                          sample_log_prob=lp_keys if composite else lp_keys[0])

    # ------------------------------------------------------------------ keys
    def set_keys(self, **kwargs) -> None:
        """Rename the tensordict keys the loss reads (``None`` restores a default); see ``_AcceptedKeys``."""
        accepted = list(self._AcceptedKeys.__dataclass_fields__)
        for name in kwargs:
            if name not in accepted:
                close = difflib.get_close_matches(name, accepted, n=1)
                hint = f" Did you mean {close[0]!r}?" if close else ""
                raise ValueError(
                    f"{type(self).__name__}.set_keys: {name!r} is not a key name.{hint} Accepted: {', '.join(accepted)}."
                )
        super().set_keys(**kwargs)

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        self._in_keys = None  # no value estimator; just refresh in_keys

    @staticmethod
    def _as_key_list(key: NestedKey | Sequence[NestedKey]) -> list[NestedKey]:
        return list(key) if isinstance(key, list) else [key]

    @property
    def in_keys(self) -> list[NestedKey]:
        if self._in_keys is None:
            keys = list(self.actor_network.in_keys)
            k = self.tensor_keys
            for key in [*self._as_key_list(k.action), *self._as_key_list(k.sample_log_prob), k.advantage]:
                if key not in keys:
                    keys.append(key)
            self._in_keys = keys
        return self._in_keys

    @property
    def out_keys(self) -> list[str]:
        keys = ["loss_objective"]
        if self.kl_to_ref_coeff is not None:
            keys += ["loss_kl_to_ref", "kl_to_ref"]
        if self.kl_to_inference_coeff is not None:
            keys += ["loss_kl_to_inference", "kl_to_inference"]
        if bool(self.entropy_coeff != 0):
            keys.append("loss_entropy")
        keys += ["clip_fraction", "mean_ratio", "max_ratio", "ESS", "kl_approx", "entropy"]
        return keys + (["kl_mask_fraction"] if self.kl_mask_threshold is not None else [])

    # --------------------------------------------------------- coefficients
    def __setattr__(self, name: str, value) -> None:
        """Schedulable coefficients: ``loss.kl_to_ref_coeff = 0.1`` updates the buffer in place.

        ``None`` switches an optional term off; a number switches it back on. ``kl_to_ref_coeff``
        can only be switched on if the loss holds a reference (it was not built with ``None``).
        """
        if name in self._optional_coeffs and "_buffers" in self.__dict__ and "kl_estimator" in self.__dict__:
            if value is not None and name == "kl_to_ref_coeff" and self.ref_actor_network_params is None:
                raise ValueError(
                    "kl_to_ref_coeff cannot be switched on: this GRPOLoss was built with kl_to_ref_coeff=None and "
                    "holds no reference policy. Build it with kl_to_ref_coeff=0.0 (it then copies the actor as the "
                    "reference) and schedule the coefficient from there, or pass reference=..."
                )
            if value is not None and self._buffers.get(name) is None:  # off -> on: a buffer again
                self.__dict__.pop(name, None)
                self._buffers.pop(name, None)
                device = self.clip_epsilon_low.device
                self.register_buffer(name, torch.as_tensor(value, dtype=torch.get_default_dtype(), device=device))
                return
        super().__setattr__(name, value)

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

    def _get_action(self, tensordict: TensorDictBase, composite: bool) -> torch.Tensor | TensorDictBase:
        keys = self._as_key_list(self.tensor_keys.action)
        missing = [k for k in keys if k not in tensordict.keys(True)]
        if missing:
            raise KeyError(
                f"no taken action at {missing[0]!r} in the batch: collect with the actor (it writes its "
                "dist_sample_keys) or point the loss at your key with loss.set_keys(action=...)."
            )
        if composite:
            action = tensordict.select(*keys)
            grads = [k for k, v in action.items(True, True) if v.requires_grad]
        else:
            action = tensordict.get(keys[0])
            grads = [keys[0]] if action.requires_grad else []
        if grads:
            raise RuntimeError(f"the stored action {grads[0]!r} requires grad; detach it.")
        return action

    def _log_prob(
        self, tensordict: TensorDictBase, params: TensorDictParams
    ) -> tuple[torch.Tensor, D.Distribution]:
        """Log-prob of the stored action ``[*B]`` and the distribution, under ``params``."""
        with params.to_module(self.actor_network):
            dist = self.actor_network.get_dist(tensordict)
        action = self._get_action(tensordict, isinstance(dist, CompositeDistribution))
        log_prob = _sum_event_dims(dist.log_prob(action), tensordict.shape, "the actor's log_prob")
        return log_prob, dist

    def _entropy(self, dist: D.Distribution, shape: torch.Size) -> tuple[torch.Tensor, TensorDictBase | None]:
        """Entropy ``[*B]`` (summed over heads) and, for a composite distribution, the per-head entropies.

        Analytic where the distribution has one; otherwise a Monte-Carlo estimate over
        ``samples_mc_entropy`` reparameterised samples (TorchRL's ``sample_and_log_prob``).
        """
        if isinstance(dist, CompositeDistribution):
            ent = composite_entropy(dist, self.samples_mc_entropy)
            if is_tensor_collection(ent):
                heads = TensorDict({k: _sum_event_dims(v, shape, f"entropy of {k!r}") for k, v in ent.items(True, True)},
                                   batch_size=shape)
                return _sum_event_dims(heads, shape, "the entropy"), heads
            return _sum_event_dims(ent, shape, "the entropy"), None
        if has_analytic_entropy(dist):
            return _sum_event_dims(dist.entropy(), shape, "the entropy"), None
        _, log_prob = sample_and_log_prob(dist, (self.samples_mc_entropy,),
                                          reparameterize=getattr(dist, "has_rsample", False))
        return _sum_event_dims(-log_prob.mean(0), shape, "the Monte-Carlo entropy"), None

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
        return _sum_event_dims(kl, shape, "the exact KL")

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

    def _get_advantage(self, td: TensorDictBase) -> torch.Tensor:
        key = self.tensor_keys.advantage
        advantage = td.get(key, None)
        if advantage is None:
            raise KeyError(
                f"no advantage at {key!r}: compute it first, e.g. with etp_rl.objectives.GroupAdvantage "
                "(group-relative returns), or point the loss at your key with loss.set_keys(advantage=...)."
            )
        advantage = _per_step_scalar(advantage, td.shape, f"advantage {key!r}",
                                     "An advantage has one value per step; it is never summed over extra dims.")
        if not advantage.is_floating_point():
            raise TypeError(f"advantage {key!r} has dtype {advantage.dtype}; it must be floating point (e.g. .float()).")
        bad = ~torch.isfinite(advantage)
        if bool(bad.any()):
            raise ValueError(f"advantage {key!r} has {int(bad.sum())} non-finite (NaN/inf) values on valid steps.")
        return advantage

    def _get_sample_log_prob(self, td: TensorDictBase) -> torch.Tensor:
        total = None
        for key in self._as_key_list(self.tensor_keys.sample_log_prob):
            lp = td.get(key, None)
            if lp is None:
                raise KeyError(
                    f"no sampling-time log-prob at {key!r}: build the actor with return_log_prob=True, or point "
                    "the loss at your key with loss.set_keys(sample_log_prob=...)."
                )
            if lp.requires_grad:
                raise RuntimeError(f"the stored log-prob {key!r} requires grad; detach it.")
            lp = _sum_event_dims(lp, td.shape, f"{key!r}")
            total = lp if total is None else total + lp
        return total

    def _aggregation_weights(
        self,
        tensordict: TensorDictBase,
        time_index: torch.Tensor | None,
        row_index: torch.Tensor | None,
        keep: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor | None, torch.Tensor]:
        """Per-step weights ``[M]`` summing to 1 over the kept steps (None = plain mean) and the unit count.

        The unit count is what the weights average over (steps, time steps or trajectories);
        ``reduction="sum"`` multiplies by it. ``keep`` ``[M]`` drops steps (trust-region mask).
        Override for another aggregation.
        """
        M = tensordict.shape[0]
        dtype = torch.get_default_dtype()
        if self.aggregation in ("step_mean", "none"):
            if keep is None:
                return None, torch.tensor(float(M))
            n = keep.sum()
            return keep.to(dtype) / n.clamp_min(1), n.to(dtype)
        if self.aggregation == "step_then_time":
            index = time_index
            if index is None:
                sc = tensordict.get(self.tensor_keys.step_count, None)
                if sc is None:
                    raise ValueError(
                        "aggregation='step_then_time' needs a time index: pass a [N, T] batch (time = last dim) or "
                        f"a flat batch with {self.tensor_keys.step_count!r} (StepCounter), or use 'step_mean'."
                    )
                index = _per_step_scalar(sc, tensordict.shape, f"step_count {self.tensor_keys.step_count!r}", "")
                index = index.long()
        else:  # trajectory_mean
            index = row_index
            if index is None:
                ids = tensordict.get(self.tensor_keys.traj_ids, None)
                if ids is None:
                    raise ValueError(
                        "aggregation='trajectory_mean' needs trajectories: pass a [N, T] batch (rows) or a flat "
                        f"batch with {self.tensor_keys.traj_ids!r}, or use 'step_mean'."
                    )
                index = _per_step_scalar(ids, tensordict.shape, f"traj_ids {self.tensor_keys.traj_ids!r}", "")
            _, index = torch.unique(index.reshape(-1), return_inverse=True)
        index = index.reshape(-1)
        kept = torch.ones(M, dtype=dtype, device=index.device) if keep is None else keep.to(dtype)
        counts = torch.zeros(int(index.max()) + 1, dtype=dtype, device=index.device).index_add_(0, index, kept)
        num_active = (counts > 0).sum().to(dtype)
        return kept / (counts[index] * num_active).clamp_min(1e-30), num_active

    def _reduce(self, value: torch.Tensor, weights: torch.Tensor | None, num_units: torch.Tensor,
                keep: torch.Tensor | None, valid: torch.Tensor | None, batch_shape: torch.Size) -> torch.Tensor:
        """One per-step loss term ``[M]`` -> scalar (``"mean"``/``"sum"``) or ``[*B]`` (``"none"``)."""
        if self.aggregation == "none" or self.reduction == "none":
            if keep is not None:
                value = torch.where(keep, value, torch.zeros_like(value))
            if valid is None:
                return value.reshape(batch_shape)
            return value.new_zeros(batch_shape).masked_scatter(valid, value)
        agg = value.mean() if weights is None else (value * weights).sum()
        return agg * num_units if self.reduction == "sum" else agg

    @staticmethod
    def _mean(value: torch.Tensor, weights: torch.Tensor | None) -> torch.Tensor:
        return value.mean() if weights is None else (value * weights).sum()

    def _compute_policy_objective(self, log_weight: torch.Tensor, advantage: torch.Tensor) -> torch.Tensor:
        """Per-step PPO-clip loss ``-min(r A, clip(r) A)`` ``[M]``; override for variants (see CISPOLoss)."""
        lo, hi = (-self.clip_epsilon_low).log1p(), self.clip_epsilon_high.log1p()
        gain1 = log_weight.exp() * advantage
        gain2 = log_weight.clamp(lo, hi).exp() * advantage
        return -torch.minimum(gain1, gain2)

    # ------------------------------------------------------ collection time
    @torch.no_grad()
    def compute_ref_log_prob(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Write the frozen reference's log-prob of the taken action into ``tensordict``, in place.

        Call it once per collected batch, before the update epochs: ``forward`` then reads
        ``ref_log_prob`` (key ``tensor_keys.ref_log_prob``, shape ``[*B]``, 0 on steps the loss mask
        marks invalid) instead of running the reference in every epoch. Only ``"k3_taken"`` uses it
        (``"exact"`` needs the whole reference distribution).

        Returns:
            ``tensordict``, with the new entry.
        """
        if self.ref_actor_network_params is None:
            raise RuntimeError(
                "compute_ref_log_prob needs the frozen reference, but this GRPOLoss was built with "
                "kl_to_ref_coeff=None; build it with a coefficient (0.0 holds the reference and can be scheduled)."
            )
        valid = self._valid_mask(tensordict)
        td = tensordict if valid is None else tensordict[valid]
        with _eval_mode(self.actor_network):
            lp, _ = self._log_prob(td, self.ref_actor_network_params)
        if valid is not None:
            lp = lp.new_zeros(tensordict.shape).masked_scatter(valid, lp)
        tensordict.set(self.tensor_keys.ref_log_prob, lp)
        return tensordict

    # -------------------------------------------------------------- forward
    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Compute the GRPO loss terms; ``tensordict`` is not modified."""
        td = tensordict.copy()
        batch_shape = td.shape
        time_index = row_index = None
        if td.ndim >= 2:  # [*, T]: rows are trajectories, the last dim is time
            T = batch_shape[-1]
            time_index = torch.arange(T, device=td.device).expand(batch_shape)
            rows = batch_shape[:-1].numel()
            row_index = torch.arange(rows, device=td.device).reshape(*batch_shape[:-1], 1).expand(batch_shape)
        valid = self._valid_mask(td)
        if valid is not None and not bool(valid.all()):
            if not bool(valid.any()):
                raise ValueError("the loss mask marks no valid step in this batch.")
            td = td[valid]  # [M]: padded steps never reach the actor
            if time_index is not None:
                time_index, row_index = time_index[valid], row_index[valid]
        else:
            valid = None
            if td.ndim != 1:
                td = td.reshape(-1)
                if time_index is not None:
                    time_index, row_index = time_index.reshape(-1), row_index.reshape(-1)
        shape = td.shape
        keys = self.tensor_keys
        self._check_action_mask(td)
        advantage = self._get_advantage(td)
        prev_log_prob = self._get_sample_log_prob(td)

        log_prob, dist = self._log_prob(td, self.actor_network_params)
        log_weight = log_prob - prev_log_prob  # [M]
        keep = None
        if self.kl_mask_threshold is not None:  # per-step trust region (TorchRL's KL-Mask)
            keep = 0.5 * log_weight.detach().square() <= self.kl_mask_threshold
        weights, num_units = self._aggregation_weights(td, time_index, row_index, keep)
        mean_w = weights  # diagnostics: the aggregation's weighted mean

        def reduce(value: torch.Tensor) -> torch.Tensor:
            return self._reduce(value, weights, num_units, keep, valid, batch_shape)

        out = {"loss_objective": reduce(self._compute_policy_objective(log_weight, advantage))}

        if self.kl_to_ref_coeff is not None:
            ref_dist = None
            ref_log_prob = td.get(keys.ref_log_prob, None) if self.kl_estimator == "k3_taken" else None
            if ref_log_prob is None:
                if self.ref_actor_network_params is None:
                    raise RuntimeError("kl_to_ref_coeff is set but the loss holds no reference.")
                with torch.no_grad(), _eval_mode(self.actor_network):
                    ref_log_prob, ref_dist = self._log_prob(td, self.ref_actor_network_params)
            else:
                ref_log_prob = _per_step_scalar(ref_log_prob, shape, f"ref_log_prob {keys.ref_log_prob!r}",
                                                "loss.compute_ref_log_prob(batch) writes it.")
            if self.kl_estimator == "k3_taken":  # k3 only at the taken action
                delta = ref_log_prob.detach() - log_prob
                kl = delta.exp() - delta - 1
            else:
                kl = self._exact_kl(dist, ref_dist, shape)
            out["loss_kl_to_ref"] = reduce(self.kl_to_ref_coeff * kl)
            out["kl_to_ref"] = self._mean(kl, mean_w).detach()

        if self.kl_to_inference_coeff is not None:  # k3 towards the sampling policy
            delta = prev_log_prob - log_prob
            kl_inf = delta.exp() - delta - 1
            out["loss_kl_to_inference"] = reduce(self.kl_to_inference_coeff * kl_inf)
            out["kl_to_inference"] = self._mean(kl_inf, mean_w).detach()

        use_entropy = bool(self.entropy_coeff != 0)
        with contextlib.nullcontext() if use_entropy else torch.no_grad():
            entropy, heads = self._entropy(dist, shape)
        if use_entropy:
            out["loss_entropy"] = reduce(-self.entropy_coeff * entropy)

        with torch.no_grad():
            lw = log_weight.detach()
            lo, hi = (-self.clip_epsilon_low).log1p(), self.clip_epsilon_high.log1p()
            ratio = lw.exp()
            out["clip_fraction"] = ((lw < lo) | (lw > hi)).float().mean()
            out["mean_ratio"] = ratio.mean()
            out["max_ratio"] = ratio.max()
            out["ESS"] = (2 * lw.logsumexp(0) - (2 * lw).logsumexp(0)).exp() / lw.numel()
            out["kl_approx"] = (-lw).mean()
            out["entropy"] = self._mean(entropy.detach(), mean_w)
            if heads is not None:
                out["composite_entropy"] = heads.apply(lambda h: self._mean(h.detach(), mean_w), batch_size=[])
            if keep is not None:
                out["kl_mask_fraction"] = 1.0 - keep.float().mean()
        return TensorDict(out, batch_size=[])


class DAPOLoss(GRPOLoss):
    """DAPO (Yu et al. 2025, https://arxiv.org/abs/2503.14476) as :class:`GRPOLoss` defaults.

    Clip-higher ``clip_epsilon=(0.2, 0.28)``, token-level (``"step_mean"``) aggregation and no KL
    term (``kl_to_ref_coeff=None``). DAPO's dynamic sampling is on the advantage side:
    ``GroupAdvantage(drop_zero_std_groups=True)`` removes the groups whose returns are all equal.
    Its overlong-reward shaping is task-specific and not included. Every :class:`GRPOLoss` keyword
    can still be overridden. TorchRL's name for it is ``DAPO`` (also exported here).
    """

    def __init__(
        self,
        actor_network: ProbabilisticTensorDictSequential,
        reference: nn.Module | TensorDictBase | None = None,
        *,
        clip_epsilon: float | tuple[float, float] = (0.2, 0.28),
        kl_to_ref_coeff: float | None = None,
        aggregation: Aggregation = "step_mean",
        **kwargs,
    ) -> None:
        super().__init__(actor_network, reference, clip_epsilon=clip_epsilon, kl_to_ref_coeff=kl_to_ref_coeff,
                         aggregation=aggregation, **kwargs)


DAPO = DAPOLoss


class CISPOLoss(GRPOLoss):
    r"""CISPO (MiniMax-M1, https://arxiv.org/abs/2506.13585): clipped importance-sampling weights.

    Per step ``pg_i = -sg(clip(r_i, 1 - eps_low, 1 + eps_high)) * A_i * log pi_theta(a_i)``, written
    so that its value is ``-clip(r_i) * A_i`` (TorchRL's ``CISPOLoss`` value) while its gradient is
    the paper's ``-clip(r_i) * A_i * grad log pi_theta(a_i)``: unlike the PPO clip, a clipped step
    still passes a gradient (with a bounded weight). Defaults follow the paper: no lower bound
    (``eps_low = 1``), ``eps_high = 0.28`` (tune it), ``"step_mean"`` aggregation, no KL.
    """

    def __init__(
        self,
        actor_network: ProbabilisticTensorDictSequential,
        reference: nn.Module | TensorDictBase | None = None,
        *,
        clip_epsilon: float | tuple[float, float] = (1.0, 0.28),
        kl_to_ref_coeff: float | None = None,
        aggregation: Aggregation = "step_mean",
        **kwargs,
    ) -> None:
        super().__init__(actor_network, reference, clip_epsilon=clip_epsilon, kl_to_ref_coeff=kl_to_ref_coeff,
                         aggregation=aggregation, **kwargs)

    def _compute_policy_objective(self, log_weight: torch.Tensor, advantage: torch.Tensor) -> torch.Tensor:
        lo, hi = (-self.clip_epsilon_low).log1p(), self.clip_epsilon_high.log1p()
        weight = log_weight.detach().clamp(lo, hi).exp()
        # value -w A; gradient -w A grad(log pi_theta): log_weight - sg(log_weight) is 0 with grad log pi_theta
        return -weight * advantage * (1.0 + log_weight - log_weight.detach())
