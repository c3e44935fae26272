"""``PrecisionPlanner``: the planner's speed machinery, kept apart from the network (``ETPPlanner``).

It runs the planner's two passes (``forward``, ``mlm_logits``) in the precision ``planner.cfg`` asks for:

- fp32 (default), or ``autocast_bf16``: bf16 autocast around the pass, with or without grad;
- ``bf16_inference`` (grad-free calls): a cached bf16 copy of every weight, no autocast (activations, LN and
  softmax in bf16; logits fp32);
- ``bf16_training`` (calls with grad): a *differentiable* bf16 cast of each trainable weight (its backward hands
  fp32 gradients to the fp32 master weight), frozen weights from the cached copy. Every weight is cast at most
  once per weight update; a grad-free call reuses the differentiable casts, detached.

The bf16-weight modes run the planner's own code on the copies through ``torch.func.functional_call``.

With ``text_cache`` (grad-free ``forward`` calls, i.e. rollouts), the embeddings of the previous call's
instructions are reused for the same instructions (one episode's steps), keyed on the precision mode, the text
encoder's train/eval mode and its weights. With ``pano_cache`` (grad-free calls on observations with
``("graph","node_uid")``, panorama encoder in eval mode), the panorama embeddings of the previous call are
reused for the same panorama ids: a rollout step encodes only the node it just visited, as the reference's
graph map keeps each node's embedding from its visit.

The caches hold until told the weights changed: call ``invalidate(updated_by(optimizer))`` right after every
``optimizer.step()`` (the parameters with a gradient are the ones a torch optimizer changes), and
``invalidate()`` after any other in-place change (``load_state_dict`` on the planner). Swapping parameter
*tensors* (``TensorDict.to_module``, as GRPO's frozen-reference pass does) needs no call: every entry is tied
to the parameter objects it was computed from.

The wrapper is not an ``nn.Module`` and owns no parameters: ``state_dict``, optimisers and TorchRL's functional
parameters see the planner itself (``PlannerPolicy`` registers the planner, not the wrapper).
"""

from __future__ import annotations

import functools
from collections.abc import Iterable

import torch
from tensordict import TensorDictBase
from torch import nn

from etp_rl.envs.contract import NODE_MASK
from etp_rl.models.planner import PARTS, TEXT_EMBEDS, ETPPlanner

__all__ = ["PrecisionPlanner", "updated_by"]

_ALWAYS_CAST = ("text_encoder.embeddings.token_type_embeddings.weight", "text_encoder.view_type")
"""Used outside its part (the panorama tokens' type row), so cast even when ``text`` is unused."""


def updated_by(optimizer: torch.optim.Optimizer) -> list[torch.Tensor]:
    """The parameters the optimizer's last ``step()`` changed: those holding a gradient (torch's optimizers,
    fused ones included, skip parameters whose ``grad`` is None)."""
    return [p for g in optimizer.param_groups for p in g["params"] if p.grad is not None]


class _CastCache(dict):
    """name -> (source parameter, bf16 tensor). Copies and pickles start empty (differentiable entries are not
    graph leaves, which ``deepcopy`` refuses)."""

    def __deepcopy__(self, memo) -> _CastCache:
        return _CastCache()

    def __reduce__(self):
        return _CastCache, ()


class _Method(nn.Module):
    """One planner method as a module's ``forward``, so ``functional_call`` can run any pass (``forward``,
    ``mlm_logits``) on substituted weights (names prefixed ``planner.``)."""

    def __init__(self, planner: ETPPlanner, method: str):
        super().__init__()
        self.planner, self.method = planner, method

    def forward(self, *args, **kwargs):
        return getattr(self.planner, self.method)(*args, **kwargs)


def _same(a: tuple, b: tuple) -> bool:
    return len(a) == len(b) and all(x is y for x, y in zip(a, b, strict=True))


def _same_state(a: tuple, b: tuple) -> bool:
    """Cache states ``(train mode, precision mode, weights, device)`` equal, the weights by identity."""
    return a[0:2] == b[0:2] and _same(a[2], b[2]) and a[3] == b[3]


class PrecisionPlanner:
    """Runs ``planner`` in the precision of ``planner.cfg`` (``autocast_bf16``, ``bf16_inference``,
    ``bf16_training``) with its bf16 weight copies and, per ``text_cache``, the rollout text cache.

    Args:
        planner: the network; it stays the owner of every parameter (train / eval / ``freeze`` act on it).

    Examples:
        >>> from etp_rl.envs.contract import synthetic_observation
        >>> from etp_rl.models import PlannerConfig
        >>> fast = PrecisionPlanner(ETPPlanner(PlannerConfig(bf16_inference=True)).eval())
        >>> with torch.no_grad():
        ...     fast(synthetic_observation(2)).dtype
        torch.float32
    """

    def __init__(self, planner: ETPPlanner):
        if isinstance(planner, PrecisionPlanner):
            raise TypeError("PrecisionPlanner wraps an ETPPlanner, got a PrecisionPlanner")
        self.planner = planner
        self._bf16 = _CastCache()
        self._text_cache: dict | None = None
        self._pano_cache: dict | None = None

    # ------------------------------------------------------------------ the planner's modes
    @property
    def cfg(self):
        return self.planner.cfg

    @property
    def training(self) -> bool:
        return self.planner.training

    def train(self, mode: bool = True) -> PrecisionPlanner:
        self.planner.train(mode)
        return self

    def eval(self) -> PrecisionPlanner:
        return self.train(False)

    # ------------------------------------------------------------------ invalidation
    def invalidate(self, params: Iterable[torch.Tensor] | None = None) -> None:
        """Forget what was computed from ``params`` (default: every weight), after they changed in place."""
        if params is None:
            self._bf16.clear()
            self._text_cache = self._pano_cache = None
            return
        changed = {id(p) for p in params}
        for name in [n for n, (src, _) in self._bf16.items() if id(src) in changed]:
            del self._bf16[name]
        for name in ("_text_cache", "_pano_cache"):
            c = getattr(self, name)
            if c is not None and any(id(p) in changed for p in c["state"][2]):
                setattr(self, name, None)

    def clear_text_cache(self) -> None:
        self._text_cache = None

    def clear_pano_cache(self) -> None:
        self._pano_cache = None

    # ------------------------------------------------------------------ passes
    def __call__(self, obs: TensorDictBase) -> torch.Tensor:
        return self.forward(obs)

    def forward(self, obs: TensorDictBase) -> torch.Tensor:
        """``ETPPlanner.forward`` in the configured precision: logits [*batch, N] (fp32)."""
        mode = self._mode()
        device = obs[NODE_MASK].device
        embeds = TEXT_EMBEDS in obs.keys(include_nested=True)
        encode = panos = None
        if not embeds and self.cfg.text_cache and not torch.is_grad_enabled():
            encode = functools.partial(self._cached_encode, state=self._text_state(mode, device))
        if self.cfg.pano_cache and not torch.is_grad_enabled():
            panos = functools.partial(self._cached_panos, state=self._pano_state(mode, device))
        unused = ("mlm_head", "text") if embeds else ("mlm_head",)
        return self._run(mode, device, "forward", (obs,), {"encode_keys": encode, "encode_panos": panos}, unused)

    def mlm_logits(self, input_ids_masked: torch.Tensor, attention_mask: torch.Tensor, task_id: torch.Tensor,
                   obs: TensorDictBase | None = None, positions: torch.Tensor | None = None) -> torch.Tensor:
        """``ETPPlanner.mlm_logits`` in the configured precision (fp32 logits)."""
        args = (input_ids_masked, attention_mask, task_id, obs, positions)
        return self._run(self._mode(), input_ids_masked.device, "mlm_logits", args, {}, ())

    def _mode(self) -> str:
        c = self.cfg
        if c.bf16_training if torch.is_grad_enabled() else c.bf16_inference:
            return "bf16_weights"
        return "autocast" if c.autocast_bf16 else "fp32"

    def _run(self, mode: str, device: torch.device, method: str, args: tuple, kwargs: dict,
             unused: tuple[str, ...]):
        if mode == "bf16_weights":  # the planner's code on the bf16 weights; its modes (train/eval, frozen) hold
            params = {"planner." + n: t for n, t in self._bf16_params(unused).items()}
            return torch.func.functional_call(_Method(self.planner, method), params, args, kwargs, strict=False)
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=mode == "autocast"):
            return getattr(self.planner, method)(*args, **kwargs)

    # ------------------------------------------------------------------ bf16 weights
    def _bf16_cast(self, name: str, p: torch.Tensor, differentiable: bool) -> torch.Tensor:
        """bf16 copy of one parameter, kept until ``invalidate`` names it (or another tensor takes its place). A
        differentiable copy also serves grad-free calls, detached."""
        c = self._bf16.get(name)
        if c is None or c[0] is not p or c[1].device != p.device or (differentiable and not c[1].requires_grad):
            if differentiable:
                t = p.to(torch.bfloat16)
            else:
                with torch.no_grad():
                    t = p.detach().to(torch.bfloat16)
            c = self._bf16[name] = (p, t)
        t = c[1]
        return t if differentiable or not t.requires_grad else t.detach()

    def bf16_weights(self) -> dict[str, torch.Tensor]:
        """The cached bfloat16 copy of every parameter (name -> tensor, no grad)."""
        return {n: self._bf16_cast(n, p, False) for n, p in self.planner.named_parameters()}

    def _bf16_params(self, unused: tuple[str, ...] = ()) -> dict[str, torch.Tensor]:
        """The weights of a bf16-weight call: the cached copy without grad; with grad, differentiable copies of
        the trainable parameters and plain ones of the frozen. Trainable parameters of the ``unused`` parts
        (``PARTS`` keys) are left out (they stay fp32, untouched)."""
        if not torch.is_grad_enabled():
            return self.bf16_weights()
        skip = tuple(PARTS[u] + "." for u in unused)
        return {n: self._bf16_cast(n, p, p.requires_grad) for n, p in self.planner.named_parameters()
                if not p.requires_grad or n in _ALWAYS_CAST or not n.startswith(skip)}

    # ------------------------------------------------------------------ text cache
    def _text_state(self, mode: str, device: torch.device) -> tuple:
        """What the cached embeddings depend on; the weights are the fp32 parameter objects (taken before a
        bf16-weight call swaps them)."""
        enc = self.planner.text_encoder
        return (enc.training, mode, tuple(enc.parameters()), device)

    def _pano_state(self, mode: str, device: torch.device) -> tuple:
        """What cached panorama embeddings depend on: the panorama encoder's weights and the type row it adds."""
        p = self.planner
        weights = (*p.pano_encoder.parameters(), p.text_encoder.view_type_weight)
        return (p.pano_encoder.training, mode, weights, device)

    def _cached_panos(self, ids: torch.Tensor, encode, state: tuple) -> torch.Tensor:
        """``EncodePanos`` reusing the previous cached call's embeddings of the same panorama ids [U] (sorted)."""
        c = self._pano_cache
        if c is None or not c["ids"].numel() or not _same_state(c["state"], state):
            emb = encode(torch.arange(ids.numel(), device=ids.device))
        else:
            old = c["ids"]
            pos = torch.searchsorted(old, ids).clamp_max(old.numel() - 1)
            hit = old[pos] == ids
            if bool(hit.all()):
                emb = c["emb"][pos]
            else:
                new = encode((~hit).nonzero().squeeze(1))
                emb = new.new_empty(ids.numel(), *new.shape[1:])
                emb[hit], emb[~hit] = c["emb"][pos[hit]].to(new.dtype), new
        self._pano_cache = {"state": state, "ids": ids, "emb": emb}
        return emb

    def _cached_encode(self, uniq: torch.Tensor, state: tuple) -> torch.Tensor:
        """``ETPPlanner.encode_keys`` reusing the embeddings of instructions seen in the previous cached call."""
        c = self._text_cache
        if c is None or not _same_state(c["state"], state):
            emb = self.planner.encode_keys(uniq)
        else:
            Lmax = max(uniq.shape[1], c["keys"].shape[1])
            pad = lambda k: nn.functional.pad(k, (0, Lmax - k.shape[1]), value=-1)
            uk, ck = pad(uniq), pad(c["keys"])
            eq = (uk[:, None, :] == ck[None, :, :]).all(-1)  # [U,K]
            hit, which = eq.any(1), eq.float().argmax(1)
            cemb = nn.functional.pad(c["emb"], (0, 0, 0, Lmax - c["emb"].shape[1]))
            emb = cemb[which]
            if not bool(hit.all()):
                new = self.planner.encode_keys(uniq[~hit])
                new = nn.functional.pad(new, (0, 0, 0, Lmax - new.shape[1]))
                emb = emb.clone()
                emb[~hit] = new.to(emb.dtype)
            emb = emb[:, : uniq.shape[1] - 1]
        self._text_cache = {"state": state, "keys": uniq, "emb": emb}
        return emb
