"""Proof of reuse: critic-free GRPO on CartPole-v1 through TorchRL's gymnasium wrapper.

etp-rl pieces only (nothing navigation-specific): ``GroupRollout`` (G rollouts per start state,
gym envs seeded alike per group; TorchRL's ``GymWrapper`` over a gymnasium ``SyncVectorEnv``, or
``SerialEnv`` of ``GymEnv`` with ``--env serial``) + ``GroupAdvantage`` + ``GRPOLoss``
on a ``ProbabilisticActor`` (2x64 MLP, Categorical), no value network. Side by side, the yardstick:
a plain critic-free GRPO in a few lines of torch + gymnasium with the same settings (G = 8,
8 groups per iteration, mu = 4 full-batch epochs, beta = 0.04, eps = 0.2, Adam). Both report the
greedy return (mean over 8 fixed start states, up to 500) against training env steps.

    python benchmarks/grpo_cartpole.py                      # 3 seeds, ~12 iterations, PNG + table
    python benchmarks/grpo_cartpole.py --seeds 0 --iters 4  # quick look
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
from torchrl.envs import EnvBase, ExplorationType, GymEnv, GymWrapper, SerialEnv
from torchrl.modules import ProbabilisticActor

from etp_rl.collectors import GroupRollout, group_rollout
from etp_rl.objectives import GroupAdvantage, GRPOLoss

EVAL_SEED = 10**6  # eval start states: seeds EVAL_SEED + [0, 8), never used in training


def make_mlp() -> nn.Module:
    return nn.Sequential(nn.Linear(4, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(), nn.Linear(64, 2))


# --------------------------------------------------------------------------- etp-rl + TorchRL
def make_vector(n: int) -> gym.vector.SyncVectorEnv:
    """n CartPoles in one process; SAME_STEP auto-reset (TorchRL's GymWrapper requires it)."""
    return gym.vector.SyncVectorEnv([lambda: gym.make("CartPole-v1")] * n,
                                    autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)


def make_env(n: int, kind: str) -> EnvBase:
    """TorchRL env over n CartPoles: 'vector' = GymWrapper(SyncVectorEnv) (fast), 'serial' = SerialEnv(GymEnv)."""
    if kind == "vector":
        return GymWrapper(make_vector(n), categorical_action_encoding=True)  # integer actions
    return SerialEnv(n, lambda: GymEnv("CartPole-v1", categorical_action_encoding=True))


def run_torchrl(seed: int, args: argparse.Namespace) -> list[tuple[int, float]]:
    torch.manual_seed(seed)
    body = TensorDictModule(make_mlp(), in_keys=["observation"], out_keys=["logits"])  # same init as plain
    B = args.group_size * args.num_groups
    env = make_env(B, args.env)
    eval_env = make_env(8, args.env)
    actor = ProbabilisticActor(
        body, in_keys=["logits"], out_keys=["action"],
        distribution_class=torch.distributions.Categorical, return_log_prob=True,
    )
    rollouts = GroupRollout(env, actor, group_size=args.group_size, max_steps=500, seed=seed * 10**5)
    advantage = GroupAdvantage(group_size=args.group_size)
    loss = GRPOLoss(actor, kl_to_ref_coeff=args.beta, aggregation=args.aggregation, clip_epsilon=0.2)
    optim = torch.optim.Adam(loss.parameters(), lr=args.lr)

    def greedy_return() -> float:
        data = group_rollout(
            eval_env, actor, torch.arange(8), group_size=1, max_steps=500, seed=EVAL_SEED,
            exploration_type=ExplorationType.DETERMINISTIC,
        )
        return float(data["episode_return"][:, 0].mean())

    curve = [(0, greedy_return())]
    for _ in range(args.iters):
        # collect
        batch = advantage(rollouts.rollout())
        # update: mu full-batch epochs on the same batch (stored log-probs = pi_old)
        for _ in range(args.epochs):
            out = loss(batch)
            total = sum(v for k, v in out.items() if k.startswith("loss_"))
            optim.zero_grad()
            total.backward()
            optim.step()
        curve.append((rollouts.env_steps, greedy_return()))
    env.close()
    eval_env.close()
    return curve


# --------------------------------------------------------------------------- plain torch yardstick
def run_plain(seed: int, args: argparse.Namespace) -> list[tuple[int, float]]:
    torch.manual_seed(seed)
    pi = make_mlp()  # same initial weights as the etp-rl run of this seed (paired comparison)
    G, K, B = args.group_size, args.num_groups, args.group_size * args.num_groups
    venvs = {n: make_vector(n) for n in (B, 8)}
    ref = make_mlp()
    ref.load_state_dict(pi.state_dict())
    opt = torch.optim.Adam(pi.parameters(), lr=args.lr)

    def play(seeds: list[int], greedy: bool):
        venv = venvs[len(seeds)]
        obs = torch.as_tensor(venv.reset(seed=seeds)[0], dtype=torch.float32)
        alive = torch.ones(len(seeds), dtype=torch.bool)
        O, A, LP, V, R = [], [], [], [], torch.zeros(len(seeds))
        for _ in range(500):
            with torch.no_grad():
                logits = pi(obs)
            a = logits.argmax(-1) if greedy else torch.distributions.Categorical(logits=logits).sample()
            O.append(obs), A.append(a), V.append(alive.clone())
            LP.append(torch.log_softmax(logits, -1).gather(-1, a[:, None]).squeeze(-1))
            o, r, term, trunc, _ = venv.step(a.numpy())
            R += torch.as_tensor(r, dtype=torch.float32) * alive
            alive &= ~torch.as_tensor(term | trunc)
            obs = torch.as_tensor(o, dtype=torch.float32)
            if not alive.any():
                break
        return torch.stack(O, 1), torch.stack(A, 1), torch.stack(LP, 1), torch.stack(V, 1), R

    def greedy_return() -> float:
        return float(play([EVAL_SEED + i for i in range(8)], greedy=True)[4].mean())

    curve, steps, next_group = [(0, greedy_return())], 0, 0
    for _ in range(args.iters):
        seeds = [seed * 10**5 + next_group + i // G for i in range(B)]
        next_group += K
        O, A, LP, V, R = play(seeds, greedy=False)
        steps += int(V.sum())
        Rg = R.view(K, G)
        adv = ((Rg - Rg.mean(1, keepdim=True)) / (Rg.std(1, unbiased=False, keepdim=True) + 1e-8)).view(B, 1)
        adv = adv.expand_as(LP)
        with torch.no_grad():
            ref_lp = torch.log_softmax(ref(O), -1).gather(-1, A[..., None]).squeeze(-1)
        for _ in range(args.epochs):
            lp = torch.log_softmax(pi(O), -1).gather(-1, A[..., None]).squeeze(-1)
            ratio = (lp - LP).exp()
            pg = -torch.min(ratio * adv, ratio.clamp(0.8, 1.2) * adv)
            d = ref_lp - lp
            per_step = pg + args.beta * (d.exp() - d - 1)
            loss = per_step[V].mean()  # plain mean over valid steps
            opt.zero_grad()
            loss.backward()
            opt.step()
        curve.append((steps, greedy_return()))
    return curve


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    p.add_argument("--iters", type=int, default=12)
    p.add_argument("--group-size", type=int, default=8)
    p.add_argument("--num-groups", type=int, default=8)
    p.add_argument("--epochs", type=int, default=4)
    p.add_argument("--beta", type=float, default=0.04)
    p.add_argument("--lr", type=float, default=3e-3)
    p.add_argument("--aggregation", default="step_mean", choices=["step_then_time", "step_mean", "trajectory_mean"])
    p.add_argument("--env", default="vector", choices=["vector", "serial"],
                   help="GymWrapper(gymnasium SyncVectorEnv) or SerialEnv of GymEnv (~6x slower here)")
    p.add_argument("--skip-plain", action="store_true")
    p.add_argument("--out", default="benchmarks/figures/grpo_cartpole")
    p.add_argument("--plot-only", default=None, help="re-plot a saved JSON summary and exit")
    args = p.parse_args()
    if args.plot_only:
        plot(json.loads(Path(args.plot_only).read_text()), Path(args.plot_only).with_suffix(".png"))
        return
    torch.set_num_threads(1)

    results: dict[str, dict[int, list]] = {"etp_rl": {}, "plain": {}}
    timing: dict[str, float] = {}
    for name, fn in (("etp_rl", run_torchrl), ("plain", run_plain)):
        if name == "plain" and args.skip_plain:
            continue
        t0 = time.perf_counter()
        for s in args.seeds:
            results[name][s] = fn(s, args)
            print(name, "seed", s, [(st, round(r)) for st, r in results[name][s]], flush=True)
        timing[name] = time.perf_counter() - t0

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    summary = {"args": vars(args), "load_avg": os.getloadavg(), "wall_s": timing, "curves": results, "final": {}}
    for name, runs in results.items():
        if runs:
            finals = [c[-1][1] for c in runs.values()]
            first500 = [next((st for st, r in c[1:] if r >= 500), None) for c in runs.values()]
            at50k = [float(np.interp(5e4, *zip(*c))) for c in runs.values()]  # greedy return at 5e4 env steps
            summary["final"][name] = {"mean": float(np.mean(finals)), "per_seed": finals, "steps_to_500": first500,
                                      "return_at_5e4_steps": at50k}
            print(f"{name}: final greedy return {np.mean(finals):.1f} +- {np.std(finals):.1f} over seeds "
                  f"{args.seeds}; at 5e4 env steps {np.mean(at50k):.1f} +- {np.std(at50k):.1f}; "
                  f"first env-step count with greedy 500: {first500}; wall {timing[name]:.0f} s")
    print("load average", os.getloadavg())
    out.with_suffix(".json").write_text(json.dumps(summary, indent=1))
    plot(summary, out.with_suffix(".png"))


def plot(summary: dict, path: Path) -> None:
    """Faint line per seed, bold mean over seeds on a common env-step grid (up to the shortest run)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    args = summary["args"]
    fig, ax = plt.subplots(figsize=(7, 4))
    labels = {"etp_rl": f"etp-rl GRPOLoss + GroupRollout ({args['aggregation']})", "plain": "plain-torch GRPO yardstick"}
    for name, color in (("etp_rl", "tab:blue"), ("plain", "tab:orange")):
        runs = list(summary["curves"].get(name, {}).values())
        if not runs:
            continue
        for c in runs:
            st, r = zip(*c)
            ax.plot(st, r, color=color, alpha=0.2, lw=1)
        grid = np.linspace(0, min(c[-1][0] for c in runs), 60)
        mean = np.mean([np.interp(grid, *zip(*c)) for c in runs], axis=0)
        ax.plot(grid, mean, color=color, lw=2.5, label=f"{labels[name]}, mean of {len(runs)} seeds")
    ax.axhline(500, color="gray", ls=":", lw=1)
    ax.axvline(5e4, color="gray", ls="--", lw=0.8)
    ax.set_xlabel("training env steps")
    ax.set_ylabel("greedy return (8 fixed starts)")
    ax.set_title(f"CartPole-v1, critic-free GRPO: G={args['group_size']}, {args['num_groups']} groups/iter, "
                 f"mu={args['epochs']}, beta={args['beta']}, lr={args['lr']}", fontsize=9)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print("wrote", path)


if __name__ == "__main__":
    main()
