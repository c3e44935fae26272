"""Continuous control with critic-free GRPO: Pendulum-v1 with a TanhNormal actor.

etp-rl pieces only: ``GroupRollout`` over TorchRL's ``GymWrapper`` of a gymnasium ``SyncVectorEnv``
(the G members of a group reset with the same seed, so they start from the same state),
``GroupAdvantage`` and ``GRPOLoss`` with the reference log-probs stored once per batch
(``loss.compute_ref_log_prob``). The actor is a 2x64 tanh MLP giving the mean and a state-independent
log-std of a ``TanhNormal`` on the action box [-2, 2]; no value network. Reported: the greedy return
(mean action; mean over 8 fixed held-out start states) after every iteration.

    python benchmarks/grpo_pendulum.py                    # 3 seeds, PNG + JSON in benchmarks/figures/
    python benchmarks/grpo_pendulum.py --seeds 0 --iters 5
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.envs import ExplorationType, GymWrapper
from torchrl.modules import ProbabilisticActor, TanhNormal

from etp_rl.collectors import GroupRollout, group_rollout
from etp_rl.objectives import GroupAdvantage, GRPOLoss

EVAL_SEED = 10**6
TASK, MAX_STEPS = "Pendulum-v1", 200


def make_env(n: int) -> GymWrapper:
    venv = gym.vector.SyncVectorEnv([lambda: gym.make(TASK)] * n, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    return GymWrapper(venv)


class GaussianHead(nn.Module):
    """obs -> (loc, scale): an MLP mean and a learned, state-independent log-std."""

    def __init__(self, obs_dim: int, act_dim: int, init_log_std: float) -> None:
        super().__init__()
        self.mean = nn.Sequential(nn.Linear(obs_dim, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(),
                                  nn.Linear(64, act_dim))
        self.log_std = nn.Parameter(torch.full((act_dim,), init_log_std))

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc = self.mean(obs)
        return loc, self.log_std.clamp(-3.0, 1.0).exp().expand_as(loc)


def make_actor(env: GymWrapper, init_log_std: float) -> ProbabilisticActor:
    spec = env.action_spec
    body = TensorDictModule(GaussianHead(env.observation_spec["observation"].shape[-1], spec.shape[-1], init_log_std),
                            in_keys=["observation"], out_keys=["loc", "scale"])
    return ProbabilisticActor(body, in_keys=["loc", "scale"], out_keys=["action"], distribution_class=TanhNormal,
                              distribution_kwargs={"low": spec.space.low[0], "high": spec.space.high[0]},
                              return_log_prob=True)


def run(seed: int, args: argparse.Namespace) -> list[tuple[int, float]]:
    B = args.group_size * args.num_groups
    env, eval_env = make_env(B), make_env(8)
    torch.manual_seed(seed)
    actor = make_actor(env, args.init_log_std)
    rollouts = GroupRollout(env, actor, group_size=args.group_size, max_steps=MAX_STEPS, seed=seed * 10**5)
    advantage = (GroupAdvantage(group_size=args.group_size) if args.episode_advantage else
                 GroupAdvantage(group_size=args.group_size, reward_to_go=True, gamma=args.gamma))
    loss = GRPOLoss(actor, kl_to_ref_coeff=args.beta, aggregation=args.aggregation, clip_epsilon=0.2)
    optim = torch.optim.Adam(loss.parameters(), lr=args.lr)

    def greedy_return() -> float:
        data = group_rollout(eval_env, actor, torch.arange(8), group_size=1, max_steps=MAX_STEPS, seed=EVAL_SEED,
                             exploration_type=ExplorationType.DETERMINISTIC)
        return float(data["episode_return"][:, 0].mean())

    curve = [(0, greedy_return())]
    for it in range(args.iters):
        batch = advantage(rollouts.rollout())
        loss.compute_ref_log_prob(batch)
        for _ in range(args.epochs):  # an epoch = one pass over the batch in `minibatches` gradient steps
            for rows in torch.randperm(B).chunk(args.minibatches):  # minibatches of whole trajectories
                out = loss(batch[rows])
                optim.zero_grad()
                sum(v for k, v in out.items() if k.startswith("loss_")).backward()
                optim.step()
        curve.append((rollouts.env_steps, greedy_return()))
        print(f"  seed {seed} it {it + 1}: greedy {curve[-1][1]:.0f}, sampled "
              f"{float(batch['episode_return'][:, 0].mean()):.0f}, std {float(actor.module[0].module.log_std.detach().exp()[0]):.2f}",
              flush=True)
    env.close()
    eval_env.close()
    return curve


def plot(summary: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = summary["args"]
    fig, ax = plt.subplots(figsize=(7, 4))
    runs = list(summary["curves"].values())
    for c in runs:
        ax.plot(*zip(*c), color="tab:blue", alpha=0.25, lw=1)
    grid = np.linspace(0, min(c[-1][0] for c in runs), 80)
    ax.plot(grid, np.mean([np.interp(grid, *zip(*c)) for c in runs], 0), color="tab:blue", lw=2.5,
            label=f"GRPOLoss + GroupRollout, mean of {len(runs)} seeds")
    ax.set_xlabel("training env steps")
    ax.set_ylabel("greedy return (8 fixed starts)")
    adv = "one advantage per trajectory" if a["episode_advantage"] else f"reward-to-go, gamma={a['gamma']}"
    ax.set_title(f"{TASK}, TanhNormal, critic-free GRPO ({adv}): G={a['group_size']}, {a['num_groups']} groups/iter,\n"
                 f"{a['epochs']} epochs x {a['minibatches']} minibatches, beta={a['beta']}, lr={a['lr']}", fontsize=9)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print("wrote", path)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--iters", type=int, default=20)
    p.add_argument("--group-size", type=int, default=8)
    p.add_argument("--num-groups", type=int, default=16)
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--minibatches", type=int, default=8)
    p.add_argument("--gamma", type=float, default=0.95)
    p.add_argument("--beta", type=float, default=0.0)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--init-log-std", type=float, default=0.0)
    p.add_argument("--aggregation", default="step_mean")
    p.add_argument("--episode-advantage", action="store_true",
                   help="one advantage per trajectory (plain GRPO) instead of the group-relative reward-to-go")
    p.add_argument("--out", default="benchmarks/figures/grpo_pendulum")
    p.add_argument("--plot-only", default=None)
    args = p.parse_args()
    if args.plot_only:
        plot(json.loads(Path(args.plot_only).read_text()), Path(args.plot_only).with_suffix(".png"))
        return
    torch.set_num_threads(1)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    curves, t0 = {}, time.perf_counter()
    for s in args.seeds:
        curves[str(s)] = run(s, args)
        print(f"seed {s}: {[round(r) for _, r in curves[str(s)]]}", flush=True)
        summary = {"args": vars(args), "load_avg": os.getloadavg(), "wall_s": time.perf_counter() - t0,
                   "curves": curves}
        out.with_suffix(".json").write_text(json.dumps(summary, indent=1))
    finals = [c[-1][1] for c in curves.values()]
    starts = [c[0][1] for c in curves.values()]
    print(f"greedy return {np.mean(starts):.0f} -> {np.mean(finals):.0f} +- {np.std(finals):.0f} over seeds "
          f"{args.seeds}; wall {time.perf_counter() - t0:.0f} s")
    plot(summary, out.with_suffix(".png"))


if __name__ == "__main__":
    main()
