"""``shuffle_instructions``: every trajectory gets exactly one other trajectory's instruction."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from etp_rl.envs.contract import ATTENTION_MASK, INPUT_IDS
from etp_rl.stages.pretrain_data import ExpertSteps, shuffle_instructions


def _steps(lengths: list[int]) -> ExpertSteps:
    traj = torch.cat([torch.full((n,), t) for t, n in enumerate(lengths)])
    is_last = torch.cat([torch.arange(n) == n - 1 for n in lengths])
    ids = (traj[:, None] * 100 + torch.arange(6)[None]).long()  # instruction t = [100 t, 100 t + 1, ...]
    td = TensorDict({INPUT_IDS: ids, ATTENTION_MASK: torch.ones_like(ids), "step": torch.arange(len(traj))},
                    batch_size=[len(traj)])
    return ExpertSteps(td, traj, is_last)


@pytest.mark.parametrize("seed", [0, 1, 7])
def test_shuffle_is_a_derangement_constant_within_trajectories(seed):
    data = _steps([3, 1, 4, 2, 5])
    out = shuffle_instructions(data, seed=seed)
    donor = out.steps[INPUT_IDS][:, 0] // 100  # which trajectory's text each step now carries
    assert (donor != data.traj).all()  # nobody keeps its own instruction
    for t in range(data.num_traj):  # one donor per trajectory, used by exactly one trajectory
        assert donor[data.traj == t].unique().numel() == 1
    per_traj = torch.stack([donor[data.traj == t][0] for t in range(data.num_traj)])
    assert sorted(per_traj.tolist()) == list(range(data.num_traj))
    assert torch.equal(out.steps["step"], data.steps["step"])  # everything else untouched
    assert torch.equal(data.steps[INPUT_IDS][:, 0] // 100, data.traj)  # the input is not modified


def test_shuffle_needs_two_trajectories():
    with pytest.raises(ValueError, match="at least 2"):
        shuffle_instructions(_steps([4]))


if __name__ == "__main__":
    pytest.main([__file__])
