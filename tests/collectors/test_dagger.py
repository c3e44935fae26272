"""DAgger mixing schedule, mixing policy and loss, on a toy chain world with an expert label."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Binary, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase
from torchrl.modules import MaskedCategorical, ProbabilisticActor

from etp_rl.collectors.dagger import DAggerMixingPolicy, make_dagger_collector, teacher_ratio
from etp_rl.objectives.dagger import DAggerLoss

N_ACT = 4


class ChainEnv(EnvBase):
    """Position on a line 0..7; action 1 moves right (the expert's choice), others stay. Done at 7 or 10 steps."""

    def __init__(self, batch_size: int = 4):
        super().__init__(batch_size=torch.Size([batch_size]))
        B = batch_size
        self.observation_spec = Composite(
            obs=Unbounded(shape=(B, 8)),
            action_mask=Binary(n=N_ACT, shape=(B, N_ACT), dtype=torch.bool),
            expert_action=Categorical(N_ACT, shape=(B,), dtype=torch.int64),
            shape=(B,),
        )
        self.action_spec = Categorical(N_ACT, shape=(B,), dtype=torch.int64)
        self.reward_spec = Unbounded(shape=(B, 1))
        self.pos = torch.zeros(B, dtype=torch.long)
        self.t = torch.zeros(B, dtype=torch.long)

    def _obs(self):
        B = self.batch_size[0]
        return {
            "obs": nn.functional.one_hot(self.pos, 8).float(),
            "action_mask": torch.ones(B, N_ACT, dtype=torch.bool),
            "expert_action": torch.ones(B, dtype=torch.long),
        }

    def _reset(self, td):
        B = self.batch_size[0]
        r = td["_reset"].reshape(B) if td is not None and "_reset" in td.keys() else torch.ones(B, dtype=torch.bool)
        self.pos = torch.where(r, 0, self.pos)
        self.t = torch.where(r, 0, self.t)
        done = torch.zeros(B, 1, dtype=torch.bool)
        return TensorDict({**self._obs(), "done": done, "terminated": done.clone(), "truncated": done.clone()}, [B])

    def _step(self, td):
        a = td["action"]
        self.pos = (self.pos + (a == 1).long()).clamp_max(7)
        self.t = self.t + 1
        term = (self.pos == 7)[:, None]
        trunc = (self.t >= 10)[:, None] & ~term
        B = self.batch_size[0]
        return TensorDict(
            {**self._obs(), "reward": term.float(), "done": term | trunc, "terminated": term, "truncated": trunc}, [B]
        )

    def _set_seed(self, seed):
        torch.manual_seed(seed)


def _actor():
    body = TensorDictModule(nn.Linear(8, N_ACT), in_keys=["obs"], out_keys=["logits"])
    return ProbabilisticActor(
        body, in_keys={"logits": "logits", "mask": "action_mask"}, out_keys=["action"],
        distribution_class=MaskedCategorical, return_log_prob=True,
    )


def test_teacher_ratio_reference_sequence():
    got = [teacher_ratio(it, initial=0.75, decay_interval=2000, floor=0.15) for it in range(0, 14000, 2000)]
    want = [0.75, 0.5625, 0.421875, 0.31640625, 0.2373046875, 0.177978515625, 0.0]
    assert got == pytest.approx(want)
    assert teacher_ratio(1999) == 0.75 and teacher_ratio(12000) == 0.0
    assert teacher_ratio(29999, decay_interval=5000) == pytest.approx(0.75**6)  # RxR: never 0 within 30k


def test_teacher_ratio_minimum_keeps_the_teacher_after_the_cut():
    got = [teacher_ratio(it, decay_interval=25, floor=0.15, minimum=0.3) for it in (0, 25, 50, 75, 100, 150, 400)]
    # values above the minimum are kept; 0.237 and the cut-to-0 region are raised to 0.3
    assert got == pytest.approx([0.75, 0.5625, 0.421875, 0.31640625, 0.3, 0.3, 0.3])
    assert teacher_ratio(400, decay_interval=25, floor=0.15) == 0.0  # without it the teacher is gone
    with pytest.raises(ValueError, match="minimum"):
        teacher_ratio(0, minimum=1.5)


def test_mixing_policy_extremes_and_rate():
    torch.manual_seed(0)
    td = TensorDict(obs=torch.zeros(4000, 8), action_mask=torch.ones(4000, N_ACT, dtype=torch.bool),
                    expert_action=torch.full((4000,), 3), batch_size=[4000])
    pol = DAggerMixingPolicy(_actor(), beta=1.0)
    assert (pol(td.clone())["action"] == 3).all()
    pol.set_beta(0.0)
    out = pol(td.clone())
    assert not out["used_expert"].any() and "action_log_prob" not in out.keys()
    pol.set_beta(0.5)
    frac = pol(td.clone())["used_expert"].float().mean().item()
    assert 0.45 < frac < 0.55


def test_dagger_collector_and_loss_learn_the_expert():
    torch.manual_seed(0)
    actor = _actor()
    collector, mixer = make_dagger_collector(ChainEnv(4), actor, frames_per_batch=40, total_frames=40 * 30, beta=0.75)
    loss_fn = DAggerLoss(actor)
    opt = torch.optim.Adam(actor.parameters(), lr=0.05)
    accs = []
    for it, batch in enumerate(collector):
        mixer.set_beta(teacher_ratio(it, initial=0.75, decay_interval=10, floor=0.15))
        out = loss_fn(batch.reshape(-1))
        opt.zero_grad()
        out["loss_bc"].backward()
        opt.step()
        accs.append(out["accuracy"].item())
    collector.shutdown()
    assert accs[0] < 0.6 and min(accs[-5:]) > 0.95, accs


def test_dagger_loss_ignores_negative_labels():
    actor = _actor()
    td = TensorDict(obs=torch.randn(6, 8), action_mask=torch.ones(6, N_ACT, dtype=torch.bool),
                    expert_action=torch.tensor([0, 1, 2, -100, -100, 3]), batch_size=[6])
    out = DAggerLoss(actor)(td)
    logits = actor.module[0](td.clone())["logits"]
    want = nn.functional.cross_entropy(logits, td["expert_action"], ignore_index=-100)
    assert out["loss_bc"].item() == pytest.approx(want.item(), rel=1e-5)
    assert out["num_labels"].item() == 4


if __name__ == "__main__":
    pytest.main([__file__])
