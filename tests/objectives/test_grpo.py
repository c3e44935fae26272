"""GRPOLoss: formula and gradients vs plain torch, masks, reference, keys, epochs, continuous actors."""

from __future__ import annotations

import copy
import itertools

import pytest
import torch
from _objectives_common import (
    check_td_steady,
    make_categorical_actor,
    make_continuous_actor,
    make_masked_actor,
    make_padded_data,
    plain_grpo_loss,
)
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.modules import ProbabilisticActor, TruncatedNormal
from torchrl.objectives import ClipPPOLoss

from etp_rl.objectives import GRPOLoss


def _total(out: TensorDict) -> torch.Tensor:
    return sum(v for k, v in out.items() if k.startswith("loss_"))


CASES = list(itertools.product(
    ["step_then_time", "step_mean", "trajectory_mean"], ["k3_taken", "exact"], [0.2, (0.1, 0.3)], [True, False]
))


@pytest.mark.parametrize("aggregation,estimator,clip,pad", CASES)
def test_value_and_grad_match_plain_torch(aggregation, estimator, clip, pad):
    actor = make_masked_actor()
    data = make_padded_data(actor, pad=pad)
    loss = GRPOLoss(actor, clip_epsilon=clip, kl_to_ref_coeff=0.3, kl_estimator=estimator,
                    aggregation=aggregation, entropy_coeff=0.05)
    # make the policy differ from its frozen reference so the KL is not zero
    lin = actor.module[0].module
    with torch.no_grad():
        lin.weight.add_(0.3 * torch.randn_like(lin.weight))
    with check_td_steady(data):
        out = loss(data)
    total = _total(out)
    assert set(out.keys()) >= {"loss_objective", "loss_kl_to_ref", "loss_entropy", "clip_fraction", "mean_ratio",
                               "max_ratio", "ESS", "kl_to_ref", "entropy", "kl_approx"}
    assert all(not v.requires_grad for k, v in out.items() if not k.startswith("loss_"))
    grads = torch.autograd.grad(total, [lin.weight, lin.bias])

    ref = loss.ref_actor_network_params["module", "0", "module"]
    w = lin.weight.detach().clone().requires_grad_(True)
    b = lin.bias.detach().clone().requires_grad_(True)
    lo, hi = (clip, clip) if isinstance(clip, float) else clip
    expected = plain_grpo_loss(w, b, ref["weight"], ref["bias"], data, eps_low=lo, eps_high=hi, beta=0.3,
                               estimator=estimator, aggregation=aggregation, entropy_coeff=0.05)
    exp_grads = torch.autograd.grad(expected, [w, b])
    torch.testing.assert_close(total, expected, rtol=1e-5, atol=1e-6)
    for g, eg in zip(grads, exp_grads):
        assert torch.isfinite(g).all()
        torch.testing.assert_close(g, eg, rtol=1e-4, atol=1e-6)
    assert 0 < float(out["clip_fraction"]) < 1  # the perturbed pi_old puts ratios on both sides of the clip


def test_flat_layout_matches_padded():
    """step_count / traj_ids on a flat batch give the same loss as the padded [N, T] batch."""
    actor = make_masked_actor()
    data = make_padded_data(actor)
    N, T = data.shape
    data["step_count"] = torch.arange(T).expand(N, T).unsqueeze(-1)
    data["collector", "traj_ids"] = torch.arange(N)[:, None].expand(N, T) + 100
    flat = data[data["collector", "mask"]]
    del flat["collector", "mask"]
    for aggregation in ("step_then_time", "trajectory_mean", "step_mean"):
        loss = GRPOLoss(actor, aggregation=aggregation, kl_estimator="exact")
        torch.testing.assert_close(_total(loss(flat)), _total(loss(data)))


def test_step_mean_equals_torchrl_clip_ppo_objective():
    actor = make_categorical_actor()
    data = make_padded_data(actor, pad=False, masked=False).reshape(-1)
    ours = GRPOLoss(actor, kl_to_ref_coeff=None, aggregation="step_mean")(data)
    ppo = ClipPPOLoss(actor, critic_network=None, entropy_bonus=False)(data)
    torch.testing.assert_close(ours["loss_objective"], ppo["loss_objective"])
    torch.testing.assert_close(ours["clip_fraction"], ppo["clip_fraction"])
    torch.testing.assert_close(ours["ESS"], ppo["ESS"])
    assert "loss_kl_to_ref" not in ours and ours.keys() >= {"entropy", "mean_ratio"}


def test_update_epochs_move_ratio_and_engage_clipping():
    actor = make_categorical_actor()
    data = make_padded_data(actor, N=32, T=4, pad=False, masked=False)
    with torch.no_grad():  # on-policy batch: pi_old = pi_theta
        data["action_log_prob"] = actor.get_dist(data).log_prob(data["action"])
    loss = GRPOLoss(actor, aggregation="step_mean")
    optim = torch.optim.Adam(loss.parameters(), lr=0.05)
    fractions, ratios = [], []
    for _ in range(6):
        out = loss(data)
        fractions.append(float(out["clip_fraction"]))
        ratios.append(float(out["max_ratio"]))
        optim.zero_grad()
        _total(out).backward()
        optim.step()
    assert fractions[0] == 0.0 and ratios[0] == pytest.approx(1.0)
    assert ratios[-1] > 1.2 and fractions[-1] > 0.0


def test_reference_frozen_and_restored_from_state_dict():
    actor = make_masked_actor()
    data = make_padded_data(actor)
    loss = GRPOLoss(actor)
    ref0 = loss.ref_actor_network_params.clone()
    assert not any(p.data_ptr() == r.data_ptr() for p in loss.parameters()
                   for r in loss.ref_actor_network_params.values(True, True))
    assert len(list(loss.parameters())) == 2  # actor weight and bias only
    optim = torch.optim.SGD(loss.parameters(), lr=0.5)
    for _ in range(3):
        optim.zero_grad()
        _total(loss(data)).backward()
        optim.step()
    assert (loss.ref_actor_network_params == ref0).all()
    lin = actor.module[0].module
    assert not torch.equal(lin.weight, ref0["module", "0", "module", "weight"])  # the actor did move
    state = loss.state_dict()
    assert any("ref_actor_network_params" in k for k in state)
    fresh = GRPOLoss(make_masked_actor(seed=7))
    assert not (fresh.ref_actor_network_params == ref0).all()
    fresh.load_state_dict(state)
    assert (fresh.ref_actor_network_params == ref0).all()
    torch.testing.assert_close(_total(fresh(data)), _total(loss(data)))


def test_given_reference_and_ref_log_prob_key():
    actor, other = make_masked_actor(seed=0), make_masked_actor(seed=3)
    data = make_padded_data(actor)
    loss = GRPOLoss(actor, reference=other)
    with torch.no_grad():
        flat = data[data["collector", "mask"]]
        ref_lp = other.get_dist(flat).log_prob(flat["action"])
    data_with = data.clone()
    data_with["ref_log_prob"] = torch.zeros(data.shape)
    data_with["ref_log_prob"][data["collector", "mask"]] = ref_lp
    torch.testing.assert_close(loss(data_with)["kl_to_ref"], loss(data)["kl_to_ref"])
    data_with["ref_log_prob"] = data_with["ref_log_prob"] - 1.0  # the stored value is what gets used
    assert not torch.allclose(loss(data_with)["kl_to_ref"], loss(data)["kl_to_ref"])
    with pytest.raises(ValueError, match="parameter structure"):
        GRPOLoss(actor, reference=make_continuous_actor())


def test_reference_runs_in_eval_mode_and_modes_are_restored():
    torch.manual_seed(0)
    net = nn.Sequential(nn.Linear(5, 16), nn.Dropout(0.5), nn.Linear(16, 4), nn.Dropout(0.5))
    body = TensorDictModule(net, in_keys=["obs"], out_keys=["logits"])
    actor = ProbabilisticActor(body, in_keys=["logits"], distribution_class=torch.distributions.Categorical,
                               return_log_prob=True)
    actor.train()
    net[3].eval()  # mixed modes, as a policy with frozen parts has
    data = make_padded_data(actor, pad=False, masked=False)
    loss = GRPOLoss(actor, kl_estimator="exact", aggregation="step_mean")
    seen = []
    hook = net[1].register_forward_hook(lambda m, i, o: seen.append(m.training))
    loss(data)
    hook.remove()
    assert seen == [True, False]  # current policy with dropout, then the reference without
    assert net[1].training and not net[3].training and actor.training


def test_set_keys_round_trip_and_errors():
    actor = make_masked_actor()
    data = make_padded_data(actor)
    loss = GRPOLoss(actor)
    base = _total(loss(data))
    renamed = data.clone().rename_key_("advantage", "adv2")
    loss.set_keys(advantage="adv2")
    assert loss.tensor_keys.advantage == "adv2" and "adv2" in loss.in_keys
    torch.testing.assert_close(_total(loss(renamed)), base)
    with pytest.raises(KeyError, match="GroupAdvantage"):
        loss(data)
    loss.set_keys(advantage=None)
    assert loss.tensor_keys.advantage == "advantage"
    with pytest.raises(ValueError):
        loss.set_keys(not_a_key="x")
    with pytest.raises(ValueError, match="time index"):
        GRPOLoss(actor, aggregation="step_then_time")(data[data["collector", "mask"]])  # flat, no step_count
    bad = data.clone()
    bad["action_mask"][0, 0] = False  # a valid step with no legal action
    with pytest.raises(ValueError, match="all-False"):
        loss(bad)


def test_schedulable_buffers_and_disabled_kl():
    actor = make_masked_actor()
    loss = GRPOLoss(actor, clip_epsilon=0.2)
    loss.kl_to_ref_coeff = 0.5
    loss.clip_epsilon = (0.1, 0.3)
    assert float(loss.kl_to_ref_coeff) == 0.5 and "kl_to_ref_coeff" in dict(loss.named_buffers())
    assert loss.clip_epsilon == pytest.approx((0.1, 0.3))
    no_kl = GRPOLoss(actor, kl_to_ref_coeff=None)
    assert no_kl.ref_actor_network_params is None
    assert "loss_kl_to_ref" not in no_kl(make_padded_data(actor))
    with pytest.raises(ValueError, match="not both"):
        GRPOLoss(actor, clip_epsilon=(0.1, 0.2), clip_epsilon_high=0.3)


def test_exact_kl_masked_is_finite_with_illegal_actions():
    actor = make_masked_actor()
    data = make_padded_data(actor)
    loss = GRPOLoss(actor, kl_estimator="exact", aggregation="step_mean")
    lin = actor.module[0].module
    with torch.no_grad():
        lin.weight.mul_(3.0)
    out = loss(data)
    assert float(out["kl_to_ref"]) > 0
    out["loss_kl_to_ref"].backward()
    assert torch.isfinite(lin.weight.grad).all() and lin.weight.grad.abs().sum() > 0


def _gauss_kl(m1, s1, m2, s2):
    return (torch.log(s2 / s1) + (s1**2 + (m1 - m2) ** 2) / (2 * s2**2) - 0.5).sum(-1)


@pytest.mark.parametrize("estimator", ["k3_taken", "exact"])
def test_continuous_normal_matches_plain_torch(estimator):
    actor = make_continuous_actor("normal")
    data = make_padded_data(actor, pad=False, masked=False)
    loss = GRPOLoss(actor, kl_estimator=estimator, aggregation="step_mean", kl_to_ref_coeff=0.5)
    body = actor.module[0]
    ref_body = copy.deepcopy(body)
    lin = body.module[0]
    with torch.no_grad():
        lin.weight.add_(0.2 * torch.randn_like(lin.weight))
    total = _total(loss(data))
    out = body(data.select("obs").clone())  # the network only; the loss formula below is plain torch
    m, s = out["loc"], out["scale"]
    with torch.no_grad():
        ref_out = ref_body(data.select("obs").clone())
    mr, sr = ref_out["loc"], ref_out["scale"]
    normal = torch.distributions.Normal(m, s)
    lp = normal.log_prob(data["action"]).sum(-1)
    ratio = (lp - data["action_log_prob"]).exp()
    A = data["advantage"].squeeze(-1)
    pg = -torch.min(ratio * A, ratio.clamp(0.8, 1.2) * A)
    if estimator == "k3_taken":
        d = torch.distributions.Normal(mr, sr).log_prob(data["action"]).sum(-1) - lp
        kl = d.exp() - d - 1
    else:
        kl = _gauss_kl(m, s, mr, sr)
    torch.testing.assert_close(total, (pg + 0.5 * kl).mean(), rtol=1e-5, atol=1e-6)


def test_tanh_normal_trains_and_no_analytic_kl_raises():
    actor = make_continuous_actor("tanh")
    data = make_padded_data(actor, masked=False)
    for estimator in ("k3_taken", "exact"):  # TanhNormal: KL of the base Normals (same bijection)
        out = GRPOLoss(actor, kl_estimator=estimator, entropy_coeff=0.01)(data)
        _total(out).backward()
        assert all(torch.isfinite(p.grad).all() for p in actor.parameters())
        assert torch.isfinite(out["entropy"])  # Monte-Carlo entropy (no analytic one)
    body = TensorDictSequential(
        TensorDictModule(nn.Linear(5, 2), in_keys=["obs"], out_keys=["loc"]),
        TensorDictModule(lambda loc: loc.exp().clamp(0.1, 2.0), in_keys=["loc"], out_keys=["scale"]),
    )
    trunc = ProbabilisticActor(body, in_keys=["loc", "scale"], distribution_class=TruncatedNormal,
                               return_log_prob=True)
    tdata = make_padded_data(trunc, pad=False, masked=False)
    with pytest.raises(NotImplementedError, match="k3_taken"):
        GRPOLoss(trunc, kl_estimator="exact")(tdata)


if __name__ == "__main__":
    pytest.main([__file__])


@pytest.mark.parametrize("aggregation", ["trajectory_mean", "step_then_time", "step_mean"])
def test_joint_batch_equals_mean_of_rollout_slices_only_for_trajectory_mean(aggregation):
    """What ``rft.joint_update`` relies on: with trajectory_mean, one loss over the [groups*G, T] batch equals
    the mean of the G per-rollout-index losses (batch[s::G]), value and gradient; the other aggregations weight
    steps by the slice's lengths, so they differ."""
    actor = make_masked_actor()
    G = 4
    data = make_padded_data(actor, N=8, T=5)
    loss = GRPOLoss(actor, kl_to_ref_coeff=0.3, kl_estimator="exact", aggregation=aggregation, entropy_coeff=0.05)
    lin = actor.module[0].module
    with torch.no_grad():
        lin.weight.add_(0.3 * torch.randn_like(lin.weight))
    joint = _total(loss(data))
    sliced = sum(_total(loss(data[s::G])) for s in range(G)) / G
    if aggregation == "trajectory_mean":
        torch.testing.assert_close(joint, sliced, rtol=1e-5, atol=1e-6)
        gj = torch.autograd.grad(joint, lin.weight)[0]
        gs = torch.autograd.grad(sum(_total(loss(data[s::G])) for s in range(G)) / G, lin.weight)[0]
        torch.testing.assert_close(gj, gs, rtol=1e-5, atol=1e-6)
    else:
        assert not torch.allclose(joint, sliced, rtol=1e-4, atol=1e-5)
