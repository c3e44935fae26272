"""Grouped weight decay and the warm-up/decay schedule."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from etp_rl.runtime import lr_multiplier, make_optimizer


def test_no_decay_on_bias_and_layernorm():
    model = nn.Sequential(nn.Linear(4, 4), nn.LayerNorm(4))
    model[0].bias.requires_grad_(False)
    opt = make_optimizer(model, lr=1e-3, weight_decay=0.01)
    wd = {id(p): g["weight_decay"] for g in opt.param_groups for p in g["params"]}
    assert wd[id(model[0].weight)] == 0.01
    assert wd[id(model[1].weight)] == 0.0 and wd[id(model[1].bias)] == 0.0
    assert id(model[0].bias) not in wd  # frozen parameters are not optimised
    with pytest.raises(ValueError, match="no trainable"):
        make_optimizer(nn.Linear(2, 2).requires_grad_(False), lr=1e-3)


def test_lr_scale_by_longest_prefix_and_kept_by_the_schedule():
    from etp_rl.runtime import make_scheduler

    model = nn.ModuleDict({"enc": nn.ModuleDict({"layer": nn.Linear(4, 4), "proj": nn.Linear(4, 2)}),
                           "head": nn.Linear(2, 1)})
    opt = make_optimizer(model, lr=1e-3, weight_decay=0.01, lr_scale={"enc": 0.1, "enc.proj": 1.0})
    lr = {id(p): g["lr"] for g in opt.param_groups for p in g["params"]}
    wd = {id(p): g["weight_decay"] for g in opt.param_groups for p in g["params"]}
    assert lr[id(model["enc"]["layer"].weight)] == pytest.approx(1e-4)
    assert lr[id(model["enc"]["layer"].bias)] == pytest.approx(1e-4) and wd[id(model["enc"]["layer"].bias)] == 0.0
    assert lr[id(model["enc"]["proj"].weight)] == lr[id(model["head"].weight)] == 1e-3
    sched = make_scheduler(opt, warmup_steps=2, total_steps=10)
    sched.step()  # warm-up step 2 of 2: every group at its own peak
    assert sorted({g["lr"] for g in opt.param_groups}) == pytest.approx([1e-4, 1e-3])
    plain = make_optimizer(model, lr=1e-3)
    assert [len(g["params"]) for g in plain.param_groups] == [3, 3]  # no scale: the reference's two groups
    with pytest.raises(ValueError, match="match no parameter"):
        make_optimizer(model, lr=1e-3, lr_scale={"text_encoder": 0.1})
    with pytest.raises(ValueError, match="must be > 0"):
        make_optimizer(model, lr=1e-3, lr_scale={"enc": 0.0})


def test_schedule_known_values():
    kw = dict(warmup_steps=4, total_steps=14)
    assert [lr_multiplier(s, **kw) for s in range(4)] == [0.25, 0.5, 0.75, 1.0]
    assert lr_multiplier(9, **kw) == pytest.approx(0.5)  # linear: halfway through the decay
    assert lr_multiplier(14, **kw) == 0.0
    assert lr_multiplier(9, **kw, decay="cosine", min_lr_ratio=0.25) == pytest.approx(0.625)
    assert lr_multiplier(100, **kw, decay="constant") == 1.0
    sched_opt = torch.optim.SGD([nn.Parameter(torch.zeros(1))], lr=2.0)
    from etp_rl.runtime import make_scheduler

    sched = make_scheduler(sched_opt, **kw)
    assert sched_opt.param_groups[0]["lr"] == pytest.approx(0.5)


if __name__ == "__main__":
    pytest.main([__file__])


def test_fused_adamw_matches_the_default_update():
    """``fused=True`` runs torch's fused kernel and gives the same weights as the default loop, to rounding."""
    torch.manual_seed(0)
    models = [nn.Sequential(nn.Linear(6, 5), nn.LayerNorm(5)) for _ in range(2)]
    models[1].load_state_dict(models[0].state_dict())
    opts = [make_optimizer(m, lr=1e-2, weight_decay=0.01, fused=f) for m, f in zip(models, (False, True))]
    assert opts[1].defaults["fused"] and not opts[0].defaults["fused"]
    x = torch.randn(8, 6)
    w0 = models[0][0].weight.detach().clone()
    for _ in range(5):
        for m, o in zip(models, opts):
            o.zero_grad()
            m(x).square().mean().backward()
            o.step()
    for a, b in zip(models[0].parameters(), models[1].parameters()):
        torch.testing.assert_close(a, b, atol=1e-6, rtol=1e-5)
    assert (models[1][0].weight - w0).abs().max() > 1e-2  # the weights did move
