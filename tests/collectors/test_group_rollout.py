"""Group rollouts: identical starts per group (episode ids or gym seeds), masks, returns, fresh groups."""

from __future__ import annotations

import gymnasium as gym
import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase, ExplorationType, GymEnv, GymWrapper, SerialEnv
from torchrl.modules import ProbabilisticActor

from etp_rl.collectors import GroupRollout, flatten_trajectories, group_rollout
from etp_rl.objectives import GroupAdvantage

torch.set_num_threads(1)


class IdEnv(EnvBase):
    """Toy batched env: the start state and the episode length (2 + id % 3) come from the episode id."""

    def __init__(self, batch_size: int) -> None:
        super().__init__(batch_size=torch.Size([batch_size]))
        B = batch_size
        self.observation_spec = Composite(obs=Unbounded(shape=(B, 2)), shape=(B,))
        self.action_spec = Categorical(2, shape=(B,), dtype=torch.int64)
        self.reward_spec = Unbounded(shape=(B, 1))
        self._ids = torch.zeros(B, dtype=torch.int64)
        self._t = torch.zeros(B, dtype=torch.int64)

    def _obs(self) -> torch.Tensor:
        return torch.stack([self._ids.float(), self._t.float()], -1)

    def _reset(self, td, episode_ids=None, **kwargs):
        if episode_ids is None:
            raise ValueError("IdEnv needs episode_ids")
        self._ids = episode_ids.clone()
        self._t = torch.zeros_like(self._t)
        false = torch.zeros(*self.batch_size, 1, dtype=torch.bool)
        return TensorDict(obs=self._obs(), done=false, terminated=false.clone(), batch_size=self.batch_size)

    def _step(self, td):
        stepped = td.get("_step", torch.ones(self.batch_size, dtype=torch.bool)).reshape(self.batch_size)
        self._t = self._t + stepped.long()  # rows not stepped stay put (partial steps)
        done = (self._t >= 2 + self._ids % 3).unsqueeze(-1)
        reward = td["action"].float().unsqueeze(-1)
        return TensorDict(obs=self._obs(), reward=reward, done=done, terminated=done.clone(), batch_size=self.batch_size)

    def _set_seed(self, seed):
        pass


def test_episode_id_mode_groups_masks_and_returns():
    env = IdEnv(6)
    data = group_rollout(env, None, torch.tensor([10, 11, 12]), group_size=2, max_steps=10)
    assert data.shape[0] == 6
    assert data["group_id"][:, 0].tolist() == [10, 10, 11, 11, 12, 12]
    assert (data["group_id"] == data["group_id"][:, :1]).all()
    assert (data["obs"][0::2, 0] == data["obs"][1::2, 0]).all()  # same start within a group
    lengths = data["collector", "mask"].sum(1)
    assert lengths.tolist() == [2 + g % 3 for g in [10, 10, 11, 11, 12, 12]]
    valid = data["collector", "mask"]
    expected_return = torch.where(valid, data["action"].float(), 0.0).sum(1)
    torch.testing.assert_close(data["episode_return"][:, :, 0], expected_return[:, None].expand_as(valid))
    assert data["collector", "traj_ids"][:, 0].tolist() == list(range(6))
    adv = GroupAdvantage(group_size=2)(data)["advantage"]
    assert torch.isfinite(adv).all()
    short = group_rollout(env, None, torch.tensor([0, 1, 2]), group_size=2, max_steps=2)
    assert short.shape[1] == 2 and short["collector", "mask"].all()  # cut at max_steps: last step valid
    with pytest.raises(TypeError, match="must be integers"):
        group_rollout(env, None, torch.tensor([10.0, 11.5, 12.0]), group_size=2, max_steps=10)


def test_flatten_trajectories_marks_every_trajectory_end():
    env = IdEnv(6)
    data = group_rollout(env, None, torch.tensor([10, 11, 12]), group_size=2, max_steps=3)  # id 11 (4 steps): cut at 3
    flat = flatten_trajectories(data)
    valid = data["collector", "mask"]
    assert flat.shape == (int(valid.sum()),)
    ids = flat["collector", "traj_ids"]
    assert (ids[1:] >= ids[:-1]).all()  # trajectory after trajectory
    done = flat["next", "done"][..., 0]
    ends = torch.cat([ids[1:] != ids[:-1], torch.tensor([True])])
    assert torch.equal(done, ends)  # one done per trajectory, at its last step, cut ones included
    assert not data["next", "done"][2, 2]  # the input is not modified (group 11 was cut at 3 steps, not done)


def test_group_rollout_iterates_fresh_groups_and_counts_steps():
    env = IdEnv(4)
    rollouts = GroupRollout(env, None, group_size=2, max_steps=10, num_iters=3, first_group_id=5)
    batches = list(rollouts)
    assert [b["group_id"][:, 0].tolist() for b in batches] == [[5, 5, 6, 6], [7, 7, 8, 8], [9, 9, 10, 10]]
    assert rollouts.env_steps == sum(int(b["collector", "mask"].sum()) for b in batches)
    assert batches[1]["collector", "traj_ids"][:, 0].tolist() == [4, 5, 6, 7]
    with pytest.raises(ValueError, match="multiple of group_size"):
        GroupRollout(IdEnv(5), None, group_size=2, max_steps=3)
    with pytest.raises(ValueError, match="num_groups"):
        group_rollout(env, None, torch.tensor([0]), group_size=2, max_steps=3)


def _cartpole() -> GymEnv:
    return GymEnv("CartPole-v1", categorical_action_encoding=True)


def test_gym_serial_env_seeded_alike_per_group():
    env = SerialEnv(6, _cartpole)
    torch.manual_seed(0)
    body = TensorDictModule(nn.Linear(4, 2), in_keys=["observation"], out_keys=["logits"])
    actor = ProbabilisticActor(body, in_keys=["logits"], distribution_class=torch.distributions.Categorical,
                               return_log_prob=True)
    data = group_rollout(env, actor, torch.tensor([0, 1, 2]), group_size=2, max_steps=30, seed=123)
    start = data["observation"][:, 0]
    assert torch.equal(start[0], start[1]) and torch.equal(start[2], start[3]) and torch.equal(start[4], start[5])
    assert not torch.equal(start[0], start[2])
    assert "action_log_prob" in data and data["collector", "mask"][:, 0].all()
    again = group_rollout(env, actor, torch.tensor([0, 1, 2]), group_size=2, max_steps=30, seed=123)
    assert torch.equal(again["observation"][:, 0], start)  # same ids + seed -> same starts
    greedy = group_rollout(env, actor, torch.tensor([3, 4, 5]), group_size=2, max_steps=30,
                           exploration_type=ExplorationType.DETERMINISTIC)
    lengths = greedy["collector", "mask"].sum(1)
    assert (lengths[0::2] == lengths[1::2]).all()  # greedy members of a group replay the same episode
    env.close()


def test_gym_vector_env_seeded_alike_per_group():
    venv = gym.vector.SyncVectorEnv([lambda: gym.make("CartPole-v1")] * 4,
                                    autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    env = GymWrapper(venv, categorical_action_encoding=True)
    data = group_rollout(env, None, torch.tensor([7, 8]), group_size=2, max_steps=200)
    start = data["observation"][:, 0]
    assert torch.equal(start[0], start[1]) and torch.equal(start[2], start[3]) and not torch.equal(start[0], start[2])
    lengths = data["collector", "mask"].sum(1)
    torch.testing.assert_close(data["episode_return"][:, 0, 0], lengths.float())  # CartPole: reward 1 per step
    reference = SerialEnv(4, _cartpole)
    ref = group_rollout(reference, None, torch.tensor([7, 8]), group_size=2, max_steps=1)
    torch.testing.assert_close(ref["observation"][:, 0], start)  # same seeds -> same starts as SerialEnv
    reference.close()


if __name__ == "__main__":
    pytest.main([__file__])
