"""Group advantages: known answers, zero-variance groups, layouts, RB transform, parity with MCAdvantage."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.objectives.llm import MCAdvantage

from etp_rl.collectors import flatten_trajectories
from etp_rl.objectives import GroupAdvantage, GroupAdvantageTransform, GRPOLoss, group_advantage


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


def test_float_group_ids_and_nan_returns_raise():
    with pytest.raises(TypeError, match=r"group ids must be integers.*long\(\)"):
        group_advantage(torch.ones(4), torch.tensor([0.0, 0.0, 1.0, 1.0]))
    td = _padded_batch()
    td["group_id"] = td["group_id"].float()
    with pytest.raises(TypeError, match="float32"):
        GroupAdvantage()(td)
    with pytest.raises(ValueError, match=r"1 of 4 returns are NaN.*trajectory 2"):
        group_advantage(torch.tensor([1.0, 2.0, float("nan"), 0.0]), torch.tensor([0, 0, 1, 1]))
    td = _padded_batch()
    td["next", "reward"][0, 1] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        GroupAdvantage()(td)
    td["next", "reward"][0, 1] = 1.0
    td["next", "reward"][1, 2] = float("nan")  # on padding: ignored
    assert torch.isfinite(GroupAdvantage()(td)["advantage"]).all()


def _to_go_reference(td: TensorDict, gamma: float) -> torch.Tensor:
    """Loops: G_{i,t} normalised over the members of i's group valid at t (population std, eps 1e-8)."""
    mask, r, gid = td["collector", "mask"], td["next", "reward"][..., 0], td["group_id"]
    N, T = mask.shape
    G = torch.zeros(N, T)
    for i in range(N):
        for t in range(T):
            if mask[i, t]:
                G[i, t] = sum(gamma ** (k - t) * r[i, k] for k in range(t, T) if mask[i, k])
    adv = torch.zeros(N, T)
    for i in range(N):
        for t in range(T):
            if not mask[i, t]:
                continue
            peers = torch.stack([G[j, t] for j in range(N) if mask[j, t] and gid[j, t] == gid[i, t]])
            if peers.max() == peers.min():
                continue
            adv[i, t] = (G[i, t] - peers.mean()) / (peers.std(unbiased=False) + 1e-8)
    return adv


@pytest.mark.parametrize("gamma", [1.0, 0.9])
def test_reward_to_go_matches_loops(gamma):
    g = torch.Generator().manual_seed(3)
    N, T = 6, 5
    lengths = torch.tensor([5, 3, 5, 4, 2, 5])
    mask = torch.arange(T)[None] < lengths[:, None]
    td = TensorDict(group_id=torch.tensor([0, 0, 0, 1, 1, 1])[:, None].expand(N, T),
                    collector=TensorDict(mask=mask, batch_size=[N, T]),
                    next=TensorDict(reward=torch.where(mask, torch.rand(N, T, generator=g), 99.0).unsqueeze(-1),
                                    batch_size=[N, T]), batch_size=[N, T])
    out = GroupAdvantage(reward_to_go=True, gamma=gamma, group_size=3)(td)
    torch.testing.assert_close(out["advantage"][..., 0], _to_go_reference(td, gamma), rtol=1e-5, atol=1e-5)
    assert (out["advantage"][~mask] == 0).all()
    with pytest.raises(ValueError, match="padded"):
        GroupAdvantage(reward_to_go=True)(td[mask].set(("collector", "traj_ids"), torch.arange(int(mask.sum()))))
    with pytest.raises(ValueError, match="reward_to_go=True"):
        GroupAdvantage(gamma=0.9)


def test_mcadvantage_bridge_feeds_grpo_loss():
    """flatten_trajectories -> TorchRL's MCAdvantage in a replay buffer -> GRPOLoss, as GroupAdvantage would."""
    from _objectives_common import make_categorical_actor

    actor = make_categorical_actor()
    td = _padded_batch()
    td["obs"] = torch.randn(4, 3, 5, generator=torch.Generator().manual_seed(0))
    td["next", "done"] = torch.zeros(4, 3, 1, dtype=torch.bool)  # cut at max_steps: never done
    with torch.no_grad():
        td = actor(td)
    flat = flatten_trajectories(td)
    assert flat.shape == (int(td["collector", "mask"].sum()),)
    assert flat["next", "done"][..., 0].tolist() == [False, False, True, False, True, True, False, False, True]
    rb = ReplayBuffer(storage=LazyTensorStorage(32),
                      transform=MCAdvantage(grpo_size=2, prompt_key="group_id", trajectory_return="sum"))
    rb.extend(flat)
    sampled = rb[:]
    sampled = sampled[torch.argsort(sampled["collector", "traj_ids"], stable=True)]  # MCAdvantage writes by group
    ours = GroupAdvantage(unbiased_std=True, eps=0.0)(td)
    torch.testing.assert_close(sampled["advantage"].reshape(-1), ours["advantage"][td["collector", "mask"]].reshape(-1))
    loss = GRPOLoss(actor, aggregation="trajectory_mean")
    torch.testing.assert_close(loss(sampled)["loss_objective"], loss(ours)["loss_objective"])


def test_docstring_examples():
    import doctest
    import sys

    res = doctest.testmod(sys.modules["etp_rl.objectives.group_advantage"], optionflags=doctest.NORMALIZE_WHITESPACE)
    assert res.attempted > 3 and res.failed == 0


if __name__ == "__main__":
    pytest.main([__file__])
