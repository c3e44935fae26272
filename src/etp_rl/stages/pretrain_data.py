"""Offline pretraining samples: every step of expert trajectories, rendered once through ``TopoNavEnv``.

Each step is a self-contained observation (the contract of ``envs/contract.py``) with its SAP target: the next
ground-truth node chosen by the expert (STOP at the end). ``sample_batch`` draws partial trajectories as the
reference does (docs/reference.md §6): with probability ``stop_prob`` the whole trajectory (target STOP),
else a prefix ending at a uniformly chosen earlier step.
"""

from __future__ import annotations

import logging

import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type
from tqdm.auto import tqdm

from etp_rl.envs import TopoNavEnv
from etp_rl.envs.contract import ATTENTION_MASK, EXPERT_ACTION, INPUT_IDS
from etp_rl.models.baselines import ExpertPolicy
from etp_rl.stages.common import derangement

__all__ = ["ExpertSteps", "MixedSteps", "collect_expert_steps", "shuffle_instructions"]

log = logging.getLogger(__name__)


class ExpertSteps:
    """Steps ``[S]`` of expert trajectories, with ``traj`` [S] (trajectory index) and ``is_last`` [S]."""

    def __init__(self, steps: TensorDict, traj: torch.Tensor, is_last: torch.Tensor) -> None:
        self.steps, self.traj, self.is_last = steps, traj, is_last
        self.num_traj = int(traj.max()) + 1 if traj.numel() else 0
        self._last = torch.full((self.num_traj,), -1, dtype=torch.long)
        self._last[traj[is_last]] = is_last.nonzero().flatten()
        self._first = torch.full((self.num_traj,), -1, dtype=torch.long)
        first = torch.ones_like(is_last)
        first[1:] = traj[1:] != traj[:-1]
        self._first[traj[first]] = first.nonzero().flatten()

    def __len__(self) -> int:
        return self.steps.shape[0]

    def sample_batch(self, batch_size: int, *, stop_prob: float, generator: torch.Generator) -> TensorDict:
        """``batch_size`` partial trajectories: the last step with prob ``stop_prob``, else an earlier one."""
        t = torch.randint(0, self.num_traj, (batch_size,), generator=generator)
        first, last = self._first[t], self._last[t]
        earlier = first + (torch.rand(batch_size, generator=generator) * (last - first).float()).long()
        take_last = (torch.rand(batch_size, generator=generator) < stop_prob) | (last == first)
        return self.steps[torch.where(take_last, last, earlier)]


def shuffle_instructions(data: ExpertSteps, *, seed: int = 0) -> ExpertSteps:
    """The same steps where every trajectory carries another trajectory's instruction (a derangement).

    SAP accuracy on this copy next to the true one tells whether the planner reads its instruction at all.
    """
    if data.num_traj < 2:
        raise ValueError("shuffle_instructions needs at least 2 trajectories")
    donor = derangement(data.num_traj, seed=seed, shift=-1)  # [num_traj] whose text each trajectory takes
    src = data._first[donor[data.traj]]  # [S] a step of the donor trajectory
    steps = data.steps.clone(False)
    for key in (INPUT_IDS, ATTENTION_MASK):
        steps[key] = data.steps[key][src]
    return ExpertSteps(steps, data.traj, data.is_last)


class MixedSteps:
    """Several sources' ``ExpertSteps`` sampled in proportion to their weights (joint multi-source pretraining)."""

    def __init__(self, sources: list[tuple[ExpertSteps, float]]) -> None:
        if not sources:
            raise ValueError("MixedSteps needs at least one source")
        self.sources = [s for s, _ in sources]
        w = torch.tensor([float(w) for _, w in sources])
        if (w < 0).any() or w.sum() <= 0:
            raise ValueError(f"source weights must be >= 0 with a positive sum, got {w.tolist()}")
        self.probs = w / w.sum()

    def __len__(self) -> int:
        return sum(len(s) for s in self.sources)

    @property
    def num_traj(self) -> int:
        return sum(s.num_traj for s in self.sources)

    def sample_batch(self, batch_size: int, *, stop_prob: float, generator: torch.Generator) -> TensorDict:
        which = torch.multinomial(self.probs, batch_size, replacement=True, generator=generator)
        parts = [self.sources[k].sample_batch(int((which == k).sum()), stop_prob=stop_prob, generator=generator)
                 for k in range(len(self.sources)) if bool((which == k).any())]
        return torch.cat(parts) if len(parts) > 1 else parts[0]


@torch.no_grad()
def collect_expert_steps(env: TopoNavEnv, *, progress: bool = True, desc: str = "expert steps") -> ExpertSteps:
    """Drive a sequential-schedule env with its expert over every episode; keep each valid step."""
    policy = ExpertPolicy()
    chunks, trajs, lasts = [], [], []
    n_traj = 0
    bar = tqdm(total=len(env.scheduler.share), desc=desc, disable=not progress, dynamic_ncols=True)
    while True:
        td = env.reset()
        live = td["dataset_index"] >= 0
        if not bool(live.any()):
            break
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            traj = env.rollout(env.max_steps + 1, policy, auto_reset=False, tensordict=td, break_when_all_done=True)
        done = traj["next", "done"].squeeze(-1)  # [B,T]
        prev = torch.cat([torch.zeros_like(done[:, :1]), done[:, :-1]], 1)
        valid = (prev.long().cumsum(1) == 0) & live[:, None]
        keep = traj.exclude("next")[valid]
        rows = torch.arange(done.shape[0])[:, None].expand_as(done)[valid]
        remap = torch.full((done.shape[0],), -1, dtype=torch.long)
        remap[live] = torch.arange(int(live.sum())) + n_traj
        chunks.append(keep)
        trajs.append(remap[rows])
        lasts.append(done[valid])
        n_traj += int(live.sum())
        bar.update(int(live.sum()))
    bar.close()
    steps = torch.cat(chunks)
    traj, is_last = torch.cat(trajs), torch.cat(lasts)
    if not bool((steps[EXPERT_ACTION][is_last] == 0).all()):
        log.info("%d expert trajectories end without STOP (step limit)", int((steps[EXPERT_ACTION][is_last] != 0).sum()))
    return ExpertSteps(steps, traj, is_last)
