"""Trivial policies obey the action mask and pick what their names say."""

from __future__ import annotations

import pytest
import torch

from etp_rl.envs.contract import ACTION_MASK, EXPERT_ACTION, POS_FTS, ObsDims, synthetic_observation
from etp_rl.models.baselines import make_baseline


def test_baselines_are_legal_and_correct():
    td = synthetic_observation(64, ObsDims(max_visited=4, max_ghosts=6), generator=torch.Generator().manual_seed(0))
    mask = td[ACTION_MASK]
    for name in ("expert", "stop", "random", "forward"):
        a = make_baseline(name, seed=1)(td.clone())["action"]
        assert mask.gather(1, a[:, None]).all(), name
    assert (make_baseline("stop")(td.clone())["action"] == 0).all()
    assert torch.equal(make_baseline("expert")(td.clone())["action"], td[EXPERT_ACTION])
    fwd = make_baseline("forward")(td.clone())["action"]
    cos = td[POS_FTS][..., 1].masked_fill(~mask, -2.0)
    cos[:, 0] = -2.0
    assert torch.equal(fwd, cos.argmax(1))  # the most forward ghost (every synthetic row has one)
    picks = torch.stack([make_baseline("random", seed=s)(td.clone())["action"] for s in range(40)])
    assert (picks != picks[0]).any()  # random actually varies
    with pytest.raises(ValueError, match="known"):
        make_baseline("greedy")


if __name__ == "__main__":
    pytest.main([__file__])
