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
