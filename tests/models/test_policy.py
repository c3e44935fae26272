"""Policy wrappers: masked sampling, log-probs, argmax, temperature, dropout switches, freeze + gradients."""

from __future__ import annotations

import pytest
import torch
from _models_common import obs, tiny_planner
from tensordict.nn import InteractionType
from torchrl.envs.utils import ExplorationType, set_exploration_type

from etp_rl.envs.contract import ACTION_MASK
from etp_rl.models import PARTS, RFT_TRAINABLE, freeze, make_actor, make_policy_module


def test_masked_nodes_have_zero_probability_and_are_never_sampled():
    p = tiny_planner().eval()
    actor = make_actor(p)
    td = obs(8, seed=11)
    with torch.no_grad():
        dist = actor.get_dist(td.clone())
        probs = dist.probs
        samples = dist.sample((2000,))  # [S,B]
        out = actor(td.clone())
    mask = td[ACTION_MASK]
    assert (probs[~mask] == 0).all() and torch.allclose(probs.sum(-1), torch.ones(8))
    assert mask.gather(1, samples.T).all()
    assert {"logits", "action", "action_log_prob"} <= set(out.keys())
    torch.testing.assert_close(out["action_log_prob"], dist.log_prob(out["action"]))


def test_deterministic_is_legal_argmax_and_temperature_scales_logits():
    p = tiny_planner().eval()
    td = obs(6, seed=12)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        out = make_actor(p)(td.clone())
        hot = make_actor(p, temperature=2.0)(td.clone())
    assert torch.equal(out["action"], out["logits"].argmax(-1))
    fin = torch.isfinite(out["logits"])
    torch.testing.assert_close(hot["logits"][fin], out["logits"][fin] / 2)
    assert torch.equal(hot["action"], out["action"])


def test_dropout_in_sampling_switch():
    p = tiny_planner().train()
    td = obs(4, seed=13)
    off = make_policy_module(p, dropout_in_sampling=False)
    on = make_policy_module(p, dropout_in_sampling=True)
    with torch.no_grad(), set_exploration_type(InteractionType.RANDOM):
        a, b = off(td.clone())["logits"], off(td.clone())["logits"]
        c, d = on(td.clone())["logits"], on(td.clone())["logits"]
    assert torch.equal(a, b) and p.training  # eval for the sampling call, train mode restored
    assert not torch.equal(c, d)
    e, f = off(td.clone())["logits"], off(td.clone())["logits"]  # grad on = update pass: dropout stays
    assert not torch.equal(e, f)


@pytest.mark.parametrize("dropout_in_frozen", [True, False])
def test_freeze_gradients_and_frozen_dropout(dropout_in_frozen):
    p = tiny_planner()
    frozen = freeze(p, RFT_TRAINABLE, dropout_in_frozen=dropout_in_frozen)
    assert set(frozen) == {"text", "pano", "mlm_head"}
    p.train()
    for part in frozen:
        assert getattr(p, PARTS[part]).training == dropout_in_frozen
    assert p.dpft.training and p.sap_head.training
    actor = make_actor(p)
    td = obs(4, seed=14)
    dist = actor.get_dist(td.clone())
    dist.log_prob(td["expert_action"]).sum().backward()
    for part, attr in PARTS.items():
        grads = [q.grad for q in getattr(p, attr).parameters()]
        if part in RFT_TRAINABLE:
            # every trainable tensor gets a gradient (task rows 0 are padding and stay zero)
            names = [n for n, q in getattr(p, attr).named_parameters() if q.grad is None or not q.grad.abs().sum()]
            assert names == [] or all("task_embeddings" in n for n in names), names
        else:
            assert all(g is None for g in grads), part


def test_full_training_reaches_every_part():
    p = tiny_planner(dropout=0.0, attn_dropout=0.0, task_drop_prob=0.0)
    td = obs(4, seed=15)
    logits = make_policy_module(p)(td.clone())["logits"]
    loss = torch.nn.functional.cross_entropy(logits, td["expert_action"])
    pos = td[("instruction", "attention_mask")].clone()
    loss = loss + p.mlm_logits(td[("instruction", "input_ids")], pos, td[("instruction", "task_id")], td,
                               positions=pos).logsumexp(-1).mean()
    loss.backward()
    dead = [n for n, q in p.named_parameters() if q.grad is None]
    assert dead == [], dead


def test_freeze_unknown_part():
    with pytest.raises(ValueError, match="unknown parts"):
        freeze(tiny_planner(), ("dfpt",))


if __name__ == "__main__":
    pytest.main([__file__])
