"""GRPOLoss options and input checks, in the style of TorchRL's test/objectives: parametrised over options,
set_keys, reduction, functional / vmap use, state_dict round trips, variants (DAPO, CISPO), composite actors."""

from __future__ import annotations

import doctest
import itertools

import pytest
import torch
from _objectives_common import (
    check_td_steady,
    make_categorical_actor,
    make_continuous_actor,
    make_masked_actor,
    make_padded_data,
)
from tensordict import TensorDict
from tensordict.nn import CompositeDistribution, TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.modules import ProbabilisticActor

import etp_rl.objectives.grpo as grpo_module
from etp_rl.objectives import DAPO, CISPOLoss, DAPOLoss, GRPOLoss

AGGS = ["step_mean", "trajectory_mean", "step_then_time"]


def _total(out: TensorDict) -> torch.Tensor:
    return sum(v for k, v in out.items() if k.startswith("loss_"))


def _perturb(actor: ProbabilisticActor, scale: float = 0.3) -> None:
    """Move the policy away from its frozen reference (a KL term that is not 0)."""
    lin = actor.module[0].module
    with torch.no_grad():
        lin.weight.add_(scale * torch.randn(lin.weight.shape, generator=torch.Generator().manual_seed(5)))


# ----------------------------------------------------------------------------- input checks
@pytest.mark.parametrize("pad", [True, False])
@pytest.mark.parametrize("bad_shape", [(6, 5, 3), (6, 5, 2, 1)])
def test_advantage_of_wrong_shape_raises(bad_shape, pad):
    """An advantage with extra non-singleton dims was summed silently; it must raise, naming the shape."""
    actor = make_masked_actor()
    data = make_padded_data(actor, pad=pad)
    data["advantage"] = torch.randn(bad_shape)
    with pytest.raises(ValueError, match=r"advantage 'advantage' has shape .*; expected \((\d+,?|6, 5)\) or"):
        GRPOLoss(actor)(data)


def test_advantage_trailing_one_and_flat_shapes_agree():
    actor = make_masked_actor()
    data = make_padded_data(actor)
    loss = GRPOLoss(actor)
    flat_adv = data.clone()
    flat_adv["advantage"] = data["advantage"].squeeze(-1)
    torch.testing.assert_close(_total(loss(flat_adv)), _total(loss(data)))


def test_integer_and_nan_advantages_raise_nan_on_padding_is_ignored():
    actor = make_masked_actor()
    data = make_padded_data(actor)
    loss = GRPOLoss(actor)
    ints = data.clone()
    ints["advantage"] = torch.ones(data.shape + (1,), dtype=torch.long)
    with pytest.raises(TypeError, match="floating point"):
        loss(ints)
    nan = data.clone()
    nan["advantage"][0, 0] = float("nan")  # row 0 is full length: a valid step
    with pytest.raises(ValueError, match="1 non-finite"):
        loss(nan)
    padded = data.clone()
    invalid = ~data["collector", "mask"]
    assert invalid.any()
    padded["advantage"][invalid] = float("nan")  # NaN only where the loss mask is False: dropped
    assert torch.isfinite(_total(loss(padded)))
    torch.testing.assert_close(_total(loss(padded)), _total(loss(data)))


def test_missing_action_and_log_prob_keys_name_key_and_set_keys():
    actor = make_masked_actor()
    data = make_padded_data(actor)
    loss = GRPOLoss(actor)
    with pytest.raises(KeyError, match=r"'action'.*set_keys\(action="):
        loss(data.exclude("action"))
    with pytest.raises(KeyError, match=r"'action_log_prob'.*set_keys\(sample_log_prob="):
        loss(data.exclude("action_log_prob"))
    with pytest.raises(KeyError, match=r"set_keys\(advantage="):
        loss(data.exclude("advantage"))


def test_set_keys_typo_suggests_the_key():
    loss = GRPOLoss(make_masked_actor())
    with pytest.raises(ValueError, match=r"'advantge' is not a key name\. Did you mean 'advantage'\? Accepted: "
                                         r"advantage, action, sample_log_prob"):
        loss.set_keys(advantge="adv")
    assert loss.tensor_keys.advantage == "advantage"  # nothing was changed


@pytest.mark.parametrize("name,value", [("action", "act2"), ("sample_log_prob", "lp2"), ("advantage", "adv2"),
                                        ("ref_log_prob", "ref2")])
def test_set_keys_each_key_is_read(name, value):
    actor = make_masked_actor()
    data = make_padded_data(actor)
    loss = GRPOLoss(actor)
    loss.compute_ref_log_prob(data)
    _perturb(actor)
    base = loss(data)
    default = getattr(loss.tensor_keys, name)
    renamed = data.clone().rename_key_(default, value)
    loss.set_keys(**{name: value})
    assert value in loss.in_keys or name == "ref_log_prob"
    out = loss(renamed)
    torch.testing.assert_close(_total(out), _total(base))
    torch.testing.assert_close(out["kl_to_ref"], base["kl_to_ref"])


# ----------------------------------------------------------------------------- KL coefficients
def test_kl_cannot_be_switched_on_without_reference_but_schedules_from_zero():
    actor = make_masked_actor()
    data = make_padded_data(actor)
    no_ref = GRPOLoss(actor, kl_to_ref_coeff=None)
    with pytest.raises(ValueError, match="kl_to_ref_coeff=0.0"):
        no_ref.kl_to_ref_coeff = 0.1
    assert no_ref.kl_to_ref_coeff is None and "loss_kl_to_ref" not in no_ref(data)
    with pytest.raises(RuntimeError, match="kl_to_ref_coeff=None"):
        no_ref.compute_ref_log_prob(data)

    loss = GRPOLoss(actor, kl_to_ref_coeff=0.0)
    _perturb(actor)
    assert float(loss(data)["loss_kl_to_ref"].detach()) == 0.0
    loss.kl_to_ref_coeff = 0.5
    out = loss(data)
    torch.testing.assert_close(out["loss_kl_to_ref"], 0.5 * out["kl_to_ref"])
    assert float(out["kl_to_ref"]) > 0
    loss.kl_to_ref_coeff = None  # off ...
    assert "loss_kl_to_ref" not in loss(data) and "loss_kl_to_ref" not in loss.out_keys
    loss.kl_to_ref_coeff = 0.25  # ... and on again, the same reference
    torch.testing.assert_close(loss(data)["loss_kl_to_ref"], 0.25 * out["kl_to_ref"])
    assert "kl_to_ref_coeff" in dict(loss.named_buffers())


def test_kl_to_inference_k3_towards_sampling_policy():
    actor = make_categorical_actor()
    data = make_padded_data(actor, pad=False, masked=False)
    loss = GRPOLoss(actor, kl_to_ref_coeff=None, kl_to_inference_coeff=None)
    assert "loss_kl_to_inference" not in loss(data)
    loss.kl_to_inference_coeff = 0.3  # switched on after construction
    out = loss(data)
    with torch.no_grad():
        cur = actor.get_dist(data).log_prob(data["action"])
    d = data["action_log_prob"] - cur
    torch.testing.assert_close(out["kl_to_inference"], (d.exp() - d - 1).mean())
    torch.testing.assert_close(out["loss_kl_to_inference"], 0.3 * out["kl_to_inference"])
    on_policy = data.clone()
    on_policy["action_log_prob"] = cur
    assert float(loss(on_policy)["kl_to_inference"]) == pytest.approx(0.0, abs=1e-7)


def test_compute_ref_log_prob_matches_reference_forward_and_skips_it():
    actor = make_masked_actor()
    data = make_padded_data(actor)
    loss = GRPOLoss(actor, kl_to_ref_coeff=0.2)
    _perturb(actor)
    inside = loss(data)
    stored = loss.compute_ref_log_prob(data.clone())
    assert stored["ref_log_prob"].shape == data.shape
    assert (stored["ref_log_prob"][~data["collector", "mask"]] == 0).all()
    calls = []
    hook = actor.module[0].module.register_forward_hook(lambda *a: calls.append(1))
    out = loss(stored)
    hook.remove()
    assert len(calls) == 1  # the current policy only: no reference forward
    for key in ("loss_objective", "loss_kl_to_ref", "kl_to_ref"):
        torch.testing.assert_close(out[key], inside[key])


# ----------------------------------------------------------------------------- aggregation / reduction
@pytest.mark.parametrize("aggregation,reduction", list(itertools.product(AGGS, ["mean", "sum", "none"])))
def test_reduction(aggregation, reduction):
    actor = make_masked_actor()
    data = make_padded_data(actor)
    valid = data["collector", "mask"]
    mean = GRPOLoss(actor, aggregation=aggregation, entropy_coeff=0.1)
    loss = GRPOLoss(actor, aggregation=aggregation, entropy_coeff=0.1, reduction=reduction)
    none = GRPOLoss(actor, aggregation="none", entropy_coeff=0.1)
    _perturb(actor)
    base, out, per_step = mean(data), loss(data), none(data)
    units = {"step_mean": valid.sum(), "trajectory_mean": valid.any(-1).sum(),
             "step_then_time": valid.any(0).sum()}[aggregation].float()
    for key in ("loss_objective", "loss_kl_to_ref", "loss_entropy"):
        if reduction == "mean":
            torch.testing.assert_close(out[key], base[key])
        elif reduction == "sum":
            torch.testing.assert_close(out[key], base[key] * units)
        else:
            assert out[key].shape == data.shape and (out[key][~valid] == 0).all()
            torch.testing.assert_close(out[key], per_step[key])
        # the per-step terms and the aggregation weights give the scalar
        per_step_mean = per_step[key][valid].mean()
        if aggregation == "step_mean" and reduction == "mean":
            torch.testing.assert_close(out[key], per_step_mean)
    assert out["entropy"].shape == () and out["clip_fraction"].shape == ()  # diagnostics stay scalars
    (out["loss_objective"].sum()).backward()


def test_aggregation_none_per_step_gradients_sum_to_step_mean():
    actor = make_masked_actor()
    data = make_padded_data(actor)
    valid = data["collector", "mask"]
    per_step = GRPOLoss(actor, aggregation="none")(data)
    total = sum(per_step[k].sum() for k in ("loss_objective", "loss_kl_to_ref")) / valid.sum()
    torch.testing.assert_close(total, _total(GRPOLoss(actor, aggregation="step_mean")(data)))


def test_bad_options_raise():
    actor = make_masked_actor()
    for kwargs, match in [({"aggregation": "token_mean"}, "aggregation must be one of"),
                          ({"reduction": "max"}, "reduction must be one of"),
                          ({"samples_mc_entropy": 0}, "samples_mc_entropy"),
                          ({"kl_mask_threshold": 0.0}, "kl_mask_threshold"),
                          ({"clip_epsilon": (1.5, 0.2)}, "clip_epsilon")]:
        with pytest.raises(ValueError, match=match):
            GRPOLoss(actor, **kwargs)


# ----------------------------------------------------------------------------- KL-Mask trust region
@pytest.mark.parametrize("aggregation", AGGS)
def test_kl_mask_threshold_equals_dropping_the_far_steps(aggregation):
    actor = make_masked_actor()
    data = make_padded_data(actor)
    _perturb(actor)
    with torch.no_grad():
        lw = actor.get_dist(data[data["collector", "mask"]]).log_prob(data[data["collector", "mask"]]["action"])
        lw = lw - data[data["collector", "mask"]]["action_log_prob"]
    threshold = float((0.5 * lw.square()).median())
    loss = GRPOLoss(actor, aggregation=aggregation, kl_mask_threshold=threshold, entropy_coeff=0.05)
    with check_td_steady(data):
        out = loss(data)
    # the same loss without the option on a batch whose far steps are marked invalid
    full_lw = torch.zeros(data.shape)
    full_lw[data["collector", "mask"]] = lw
    far = data.clone()
    far["collector", "mask"] = data["collector", "mask"] & (0.5 * full_lw.square() <= threshold)
    expected = GRPOLoss(actor, aggregation=aggregation, entropy_coeff=0.05)(far)
    for key in ("loss_objective", "loss_kl_to_ref", "loss_entropy"):
        torch.testing.assert_close(out[key], expected[key])
    n_far = int((0.5 * lw.square() > threshold).sum())
    assert 0 < n_far and float(out["kl_mask_fraction"]) == pytest.approx(n_far / lw.numel())
    huge = GRPOLoss(actor, aggregation=aggregation, kl_mask_threshold=1e9, entropy_coeff=0.05)(data)
    torch.testing.assert_close(_total(huge), _total(GRPOLoss(actor, aggregation=aggregation, entropy_coeff=0.05)(data)))


# ----------------------------------------------------------------------------- variants
def test_dapo_defaults():
    actor = make_masked_actor()
    loss = DAPOLoss(actor)
    assert DAPO is DAPOLoss
    assert loss.clip_epsilon == pytest.approx((0.2, 0.28))
    assert loss.kl_to_ref_coeff is None and loss.aggregation == "step_mean"
    data = make_padded_data(actor)
    out = loss(data)
    same = GRPOLoss(actor, clip_epsilon=(0.2, 0.28), kl_to_ref_coeff=None)(data)
    torch.testing.assert_close(out["loss_objective"], same["loss_objective"])
    assert DAPOLoss(actor, kl_to_ref_coeff=0.1).kl_to_ref_coeff is not None  # every keyword can be overridden


@pytest.mark.parametrize("clip", [(1.0, 0.28), (0.2, 0.2)])
def test_cispo_value_and_gradient_match_formula(clip):
    actor = make_categorical_actor()
    data = make_padded_data(actor, pad=False, masked=False).reshape(-1)
    loss = CISPOLoss(actor, clip_epsilon=clip)
    assert loss.kl_to_ref_coeff is None and loss.aggregation == "step_mean"
    out = loss(data)
    lin = actor.module[0].module
    grads = torch.autograd.grad(out["loss_objective"], [lin.weight, lin.bias])
    # plain torch: -sg(clip(r)) A log pi (gradient), value -clip(r) A
    logits = lin(data["obs"])
    logp = torch.log_softmax(logits, -1).gather(-1, data["action"][:, None]).squeeze(-1)
    r = (logp - data["action_log_prob"]).exp()
    w = r.detach().clamp(1 - clip[0], 1 + clip[1])
    A = data["advantage"].squeeze(-1)
    torch.testing.assert_close(out["loss_objective"], (-w * A).mean())
    exp_grads = torch.autograd.grad((-w * A * logp).mean(), [lin.weight, lin.bias])
    for g, eg in zip(grads, exp_grads):
        torch.testing.assert_close(g, eg)
    assert 0 < float(out["clip_fraction"])
    # unlike the PPO clip, clipped steps still pass gradient
    ppo = GRPOLoss(actor, clip_epsilon=clip, kl_to_ref_coeff=None, aggregation="step_mean")
    clipped = ((r < 1 - clip[0]) | (r > 1 + clip[1])).detach()
    sub = data[clipped]
    g_cispo = torch.autograd.grad(loss(sub)["loss_objective"], lin.weight)[0]
    assert g_cispo.abs().sum() > 0
    assert ppo(sub)["loss_objective"].requires_grad


# ----------------------------------------------------------------------------- entropy
def _composite_actor() -> ProbabilisticActor:
    torch.manual_seed(0)
    body = TensorDictModule(nn.Linear(5, 7), in_keys=["obs"], out_keys=["h"])
    split = TensorDictModule(lambda h: (h[..., :3], h[..., 3:]), in_keys=["h"],
                             out_keys=[("params", "move", "logits"), ("params", "grip", "logits")])
    return ProbabilisticActor(
        TensorDictSequential(body, split), in_keys=["params"], out_keys=["move", "grip"],
        distribution_class=CompositeDistribution, return_log_prob=True,
        distribution_kwargs={"distribution_map": {"move": torch.distributions.Categorical,
                                                  "grip": torch.distributions.Categorical}},
    )


def test_composite_distribution_log_prob_and_entropy_per_head():
    actor = _composite_actor()
    td = TensorDict(obs=torch.randn(6, 4, 5, generator=torch.Generator().manual_seed(0)), batch_size=[6, 4])
    with torch.no_grad():
        td = actor(td)
    td["advantage"] = torch.randn(6, 4, generator=torch.Generator().manual_seed(1))
    loss = GRPOLoss(actor, entropy_coeff=0.1, kl_to_ref_coeff=None)
    assert loss.tensor_keys.action == ["move", "grip"]
    assert loss.tensor_keys.sample_log_prob == ["move_log_prob", "grip_log_prob"]
    out = loss(td)
    h = actor.module[0](td.select("obs").clone())["h"]
    move, grip = torch.distributions.Categorical(logits=h[..., :3]), torch.distributions.Categorical(logits=h[..., 3:])
    torch.testing.assert_close(out["composite_entropy", "move_entropy"], move.entropy().mean())
    torch.testing.assert_close(out["composite_entropy", "grip_entropy"], grip.entropy().mean())
    torch.testing.assert_close(out["entropy"], (move.entropy() + grip.entropy()).mean())
    torch.testing.assert_close(out["mean_ratio"], torch.tensor(1.0))  # on-policy: the heads' log-probs add up
    _total(out).backward()
    assert all(torch.isfinite(p.grad).all() and p.grad.abs().sum() > 0 for p in actor.parameters())


def test_samples_mc_entropy_is_used():
    actor = make_continuous_actor("tanh")  # no analytic entropy
    data = make_padded_data(actor, pad=False, masked=False)

    def estimate(n: int, seed: int) -> float:
        torch.manual_seed(seed)
        return float(GRPOLoss(actor, samples_mc_entropy=n, kl_to_ref_coeff=None)(data)["entropy"])

    one = [estimate(1, s) for s in range(4)]
    many = [estimate(2000, s) for s in range(4)]
    assert torch.tensor(many).std() < 0.2 * torch.tensor(one).std()


# ----------------------------------------------------------------------------- functional use, state_dict
@pytest.mark.parametrize("aggregation", AGGS)
def test_functional_call_vmap_and_grad_over_parameter_sets(aggregation):
    actor = make_masked_actor()
    data = make_padded_data(actor)
    loss = GRPOLoss(actor, aggregation=aggregation, entropy_coeff=0.01)
    params = TensorDict.from_module(loss)

    def total(actor_params):
        full = params.copy()
        full["actor_network_params"] = actor_params
        with full.to_module(loss):
            return _total(loss(data))

    ap = params["actor_network_params"].data
    other = ap.apply(lambda x: x * 1.5)
    stacked = torch.stack([ap.clone(), other], 0)
    batched = torch.vmap(total, randomness="same")(stacked)
    torch.testing.assert_close(batched, torch.stack([total(ap), total(other)]))
    assert not torch.allclose(batched[0], batched[1])
    func_grad = torch.func.grad(total)(ap.clone())
    _total(loss(data)).backward()
    torch.testing.assert_close(func_grad["module", "0", "module", "weight"], actor.module[0].module.weight.grad)


def test_call_without_tensordict():
    actor = make_categorical_actor()
    data = make_padded_data(actor, pad=False, masked=False)
    loss = GRPOLoss(actor, kl_to_ref_coeff=None)
    kwargs = {key: data.get(key) for key in loss.in_keys}
    out = loss(**kwargs)  # TorchRL's dispatch: keyword tensors in, a tuple in out_keys order out
    assert isinstance(out, tuple) and len(out) == len(loss.out_keys)
    expected = loss(data)
    for key, value in zip(loss.out_keys, out):
        torch.testing.assert_close(value, expected[key])


@pytest.mark.parametrize("cls", [GRPOLoss, DAPOLoss, CISPOLoss])
def test_state_dict_round_trip(cls):
    actor = make_masked_actor()
    data = make_padded_data(actor)
    loss = cls(actor, kl_to_ref_coeff=0.1, kl_to_inference_coeff=0.05, entropy_coeff=0.02)
    _perturb(actor)
    loss.kl_to_ref_coeff, loss.clip_epsilon = 0.3, (0.15, 0.25)  # scheduled values travel too
    state = loss.state_dict()
    assert {"kl_to_ref_coeff", "kl_to_inference_coeff", "entropy_coeff", "clip_epsilon_low"} <= set(state)
    fresh = cls(make_masked_actor(seed=9), kl_to_ref_coeff=0.1, kl_to_inference_coeff=0.05, entropy_coeff=0.02)
    assert not torch.allclose(_total(fresh(data)), _total(loss(data)))
    fresh.load_state_dict(state)
    assert fresh.clip_epsilon == pytest.approx((0.15, 0.25)) and float(fresh.kl_to_ref_coeff) == pytest.approx(0.3)
    a, b = loss(data), fresh(data)
    for key in a.keys(True, True):
        torch.testing.assert_close(b[key], a[key])


def test_docstring_examples():
    res = doctest.testmod(grpo_module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert res.attempted > 5 and res.failed == 0


if __name__ == "__main__":
    pytest.main([__file__])
