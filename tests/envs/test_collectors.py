from __future__ import annotations

import functools

import pytest
import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.collectors import Collector
from torchrl.weight_update import SharedMemWeightSyncScheme

from _box_sim import BoxSim, box_episodes, simple_tokenizer
from etp_rl.envs import make_env


def make_box_env(worker_id: int = 0, num_workers: int = 1, B: int = 4):
    torch.set_num_threads(1)
    return make_env({"num_envs": B, "max_text_len": 16, "max_steps": 4, "max_visited": 5}, sim=BoxSim(B),
                    episodes=box_episodes(24, min_dist=5), tokenizer=simple_tokenizer, worker_id=worker_id,
                    num_workers=num_workers)


class MaskedRandom(nn.Module):
    """Uniform over legal actions (global RNG: a torch.Generator attribute breaks weight sharing to workers)."""

    def __init__(self) -> None:
        super().__init__()
        self.unused = nn.Linear(1, 1)  # the multi-process weight sync needs at least one parameter

    def forward(self, mask: torch.Tensor) -> torch.Tensor:
        flat = mask.reshape(-1, mask.shape[-1]).float()
        return torch.multinomial(flat, 1).reshape(mask.shape[:-1])


def policy():
    return TensorDictModule(MaskedRandom(), in_keys=["action_mask"], out_keys=["action"])


def test_single_collector_matches_env_contract():
    c = Collector(make_box_env, policy(), frames_per_batch=32, total_frames=64, auto_register_policy_transforms=False)
    n = 0
    for data in c:
        assert data.batch_size == torch.Size([4, 8])
        a, m = data["action"], data["action_mask"]
        assert m.gather(-1, a[..., None]).all()  # every collected action was legal
        done = data["next", "done"].squeeze(-1)
        assert (data["next", "metrics", "num_steps"][done] >= 1).all()
        n += 1
    c.shutdown()
    assert n == 2


@pytest.mark.slow  # two spawned workers import torch + torchrl: ~20-30 s on the shared 2-core machine
def test_two_workers_unique_episode_ids():
    c = Collector([make_box_env, make_box_env], policy(), num_collectors=2, sync=True, frames_per_batch=64,
                  total_frames=64, create_env_kwargs=[{"worker_id": 0, "num_workers": 2},
                                                       {"worker_id": 1, "num_workers": 2}],
                  auto_register_policy_transforms=False,
                  weight_sync_schemes={"policy": SharedMemWeightSyncScheme(atomic=True)})
    ids = {0: set(), 1: set()}
    for data in c:
        w_ids = data["episode_id"]
        ds = data["dataset_index"]
        for eid, di in zip(w_ids.flatten().tolist(), ds.flatten().tolist()):
            ids[di % 2].add(eid)  # worker w owns dataset indices w, w+2, ...
    c.shutdown()
    assert ids[0] and ids[1] and not ids[0] & ids[1]


if __name__ == "__main__":
    pytest.main([__file__])
