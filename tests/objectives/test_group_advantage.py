"""Group advantages: known answers, zero-variance groups, layouts, RB transform, parity with MCAdvantage."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.objectives.llm import MCAdvantage

from etp_rl.objectives import GroupAdvantage, GroupAdvantageTransform, group_advantage


def test_known_answer_population_std():
    r = torch.tensor([1.0, 2.0, 3.0, 4.0, 10.0, 10.0, 10.0, 20.0])
    g = torch.tensor([0, 0, 0, 0, 5, 5, 5, 5])
    out = group_advantage(r, g)
    x = torch.tensor([1.0, 2.0, 3.0, 4.0])
    exp0 = (x - x.mean()) / (x.std(unbiased=False) + 1e-8)
    y = torch.tensor([10.0, 10.0, 10.0, 20.0])
    exp1 = (y - y.mean()) / (y.std(unbiased=False) + 1e-8)
    torch.testing.assert_close(out.advantage, torch.cat([exp0, exp1]))
    unb = group_advantage(r, g, unbiased_std=True).advantage
    torch.testing.assert_close(unb[:4], (x - x.mean()) / (x.std() + 1e-8))
    # group order does not matter
    perm = torch.randperm(8, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(group_advantage(r[perm], g[perm]).advantage, out.advantage[perm])


@pytest.mark.parametrize("scale_rewards", ["group", "batch", "none"])
@pytest.mark.parametrize("unbiased", [False, True])
def test_zero_variance_groups_give_exact_zero_without_nan(scale_rewards, unbiased):
    # 0.1 * 8 is not exactly representable: a raw mean would leave a residue that 1/eps amplifies
    r = torch.tensor([0.1] * 8 + [0.3, 0.7, 0.3, 0.9] + [5.0])
    g = torch.tensor([3] * 8 + [1] * 4 + [9])  # the last group has a single member
    out = group_advantage(r, g, scale_rewards=scale_rewards, unbiased_std=unbiased)
    assert torch.isfinite(out.advantage).all()
    assert (out.advantage[:8] == 0).all() and out.advantage[-1] == 0
    assert out.zero_std.tolist() == [True] * 8 + [False] * 4 + [True]
    assert out.keep.all()
    dropped = group_advantage(r, g, scale_rewards=scale_rewards, drop_zero_std_groups=True)
    assert dropped.keep.tolist() == [False] * 8 + [True] * 4 + [False]


def test_scale_rewards_batch_and_none():
    r = torch.tensor([0.0, 2.0, 1.0, 5.0])
    g = torch.tensor([0, 0, 1, 1])
    dev = torch.tensor([-1.0, 1.0, -2.0, 2.0])
    torch.testing.assert_close(group_advantage(r, g, scale_rewards="none").advantage, dev)
    torch.testing.assert_close(group_advantage(r, g, scale_rewards="batch").advantage,
                               dev / (r.std(unbiased=False) + 1e-8))


def test_group_size_check_and_shape_errors():
    with pytest.raises(ValueError, match="group_size=2"):
        group_advantage(torch.zeros(3), torch.tensor([0, 0, 1]), group_size=2)
    with pytest.raises(ValueError, match="returns"):
        group_advantage(torch.zeros(3, 1), torch.zeros(3, dtype=torch.long))


def _padded_batch() -> TensorDict:
    # 2 groups x 2 trajectories, T = 3; rewards on padding must be ignored
    mask = torch.tensor([[1, 1, 1], [1, 1, 0], [1, 0, 0], [1, 1, 1]], dtype=torch.bool)
    reward = torch.tensor([[1.0, 1.0, 1.0], [1.0, 1.0, 99.0], [2.0, 99.0, 99.0], [0.5, 0.5, 1.0]])
    gid = torch.tensor([7, 7, 8, 8])[:, None].expand(4, 3)
    return TensorDict(group_id=gid, collector=TensorDict(mask=mask, traj_ids=torch.arange(4)[:, None].expand(4, 3),
                                                         batch_size=[4, 3]),
                      next=TensorDict(reward=reward.unsqueeze(-1), batch_size=[4, 3]), batch_size=[4, 3])


def test_module_padded_layout_broadcasts_per_trajectory():
    td = _padded_batch()
    before = td.clone()
    out = GroupAdvantage()(td)
    assert (td == before).all() and "advantage" not in td  # input untouched
    adv = out["advantage"]
    assert adv.shape == (4, 3, 1)
    # returns: 3, 2 | 2, 2 -> group 7: +-1, group 8: all equal -> 0
    torch.testing.assert_close(adv[..., 0], torch.tensor([[1.0] * 3, [-1.0, -1.0, 0.0], [0.0] * 3, [0.0] * 3]))
    assert float(GroupAdvantage().frac_reward_zero_std) == 0.0
    mod = GroupAdvantage(drop_zero_std_groups=True)
    kept = mod(td)
    assert kept.shape == (2, 3) and kept["group_id"][:, 0].tolist() == [7, 7]
    assert float(mod.frac_reward_zero_std) == 0.5


def test_module_flat_layout_and_returns_key_agree_with_padded():
    td = _padded_batch()
    padded = GroupAdvantage()(td)
    flat = td[td["collector", "mask"]]
    out_flat = GroupAdvantage()(flat)
    torch.testing.assert_close(out_flat["advantage"], padded["advantage"][td["collector", "mask"]])
    # a running-sum return key (RewardSum-style): the value at the last valid step is used
    td2 = td.clone()
    rew = torch.where(td["collector", "mask"], td["next", "reward"][..., 0], 0.0)
    td2["episode_return"] = rew.cumsum(1).unsqueeze(-1)
    torch.testing.assert_close(GroupAdvantage()(td2)["advantage"], padded["advantage"])


def test_module_errors_name_the_problem():
    td = _padded_batch()
    bad = td.clone()
    bad["group_id"][0, 1] = 3
    with pytest.raises(ValueError, match="constant"):
        GroupAdvantage()(bad)
    with pytest.raises(KeyError, match="group id"):
        GroupAdvantage()(td.exclude("group_id"))
    with pytest.raises(KeyError, match="traj_ids"):
        GroupAdvantage()(td[td["collector", "mask"]].exclude(("collector", "traj_ids")))


def test_replay_buffer_transform():
    td = _padded_batch()
    rb = ReplayBuffer(storage=LazyTensorStorage(16), transform=GroupAdvantageTransform(group_size=2))
    rb.extend(td)
    assert len(rb) == 4
    torch.testing.assert_close(rb[:]["advantage"], GroupAdvantage()(td)["advantage"])
    rb_drop = ReplayBuffer(storage=LazyTensorStorage(16), transform=GroupAdvantageTransform(drop_zero_std_groups=True))
    rb_drop.extend(td)
    assert len(rb_drop) == 2


def test_parity_with_torchrl_mcadvantage_unbiased():
    """With ddof 1 (MCAdvantage's std) the numbers agree; MCAdvantage clamps std at 1e-6 instead of adding eps."""
    g = torch.Generator().manual_seed(0)
    G, K, T = 4, 3, 5
    rewards = torch.rand(K * G, T, generator=g)
    ours = group_advantage(rewards.sum(-1), torch.arange(K).repeat_interleave(G), unbiased_std=True, eps=0.0)
    mc = MCAdvantage(grpo_size=G, prompt_key="group_id", trajectory_return="sum")
    got = []
    for i in range(K * G):
        done = torch.zeros(T, 1, dtype=torch.bool)
        done[-1] = True
        traj = TensorDict(group_id=torch.full((T,), i // G),
                          next=TensorDict(reward=rewards[i].unsqueeze(-1), done=done, batch_size=[T]),
                          batch_size=[T])
        out = mc.inv(traj)
        if out is not None:
            got.append(out["advantage"].reshape(G, T)[:, 0])
    torch.testing.assert_close(torch.cat(got), ours.advantage, rtol=1e-5, atol=1e-6)


if __name__ == "__main__":
    pytest.main([__file__])
