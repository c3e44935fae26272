"""Which GRPOLoss aggregation to default to: seeds x tasks x aggregations on gymnasium discrete tasks.

Every run is the critic-free recipe of ``grpo_cartpole.py`` (``GroupRollout`` over a gymnasium
``SyncVectorEnv`` of G x groups envs, ``GroupAdvantage``, ``GRPOLoss``; 2x64 tanh MLP, Categorical,
Adam, G = 8, 8 groups per iteration, mu = 4 full-batch epochs, beta = 0.04, eps = 0.2) with only the
``aggregation`` changed. For each seed the three aggregations start from the same initial weights and
see the same start states. Reported per run: the greedy return (mean over 8 fixed held-out start
states) after every iteration. Summary per (task, aggregation): final greedy return, the mean over
the last 3 iterations, the mean over all iterations (area under the curve), and the largest drop
from the best greedy return so far (a collapse shows as a large drop).

    python benchmarks/grpo_aggregation.py                          # 5 seeds, CartPole-v1 + Acrobot-v1
    python benchmarks/grpo_aggregation.py --tasks Acrobot-v1 --seeds 0 --iters 3   # quick look
    python benchmarks/grpo_aggregation.py --summary benchmarks/figures/grpo_aggregation.json  # table + plot again

The JSON is rewritten after every run, so an interrupted study keeps what it finished.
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
from torchrl.modules import ProbabilisticActor

from etp_rl.collectors import GroupRollout, group_rollout
from etp_rl.objectives import GroupAdvantage, GRPOLoss

EVAL_SEED = 10**6  # eval start states: seeds EVAL_SEED + [0, 8), never used in training
AGGREGATIONS = ("step_mean", "trajectory_mean", "step_then_time")
MAX_STEPS = {"CartPole-v1": 500, "Acrobot-v1": 500, "MountainCar-v0": 200, "LunarLander-v3": 400}


def make_env(task: str, n: int) -> GymWrapper:
    """n copies of ``task`` in one process; SAME_STEP auto-reset (TorchRL's GymWrapper requires it)."""
    venv = gym.vector.SyncVectorEnv([lambda: gym.make(task)] * n, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    return GymWrapper(venv, categorical_action_encoding=True)  # integer actions for a Categorical actor


def make_actor(env: GymWrapper) -> ProbabilisticActor:
    obs_dim = env.observation_spec["observation"].shape[-1]
    num_actions = env.action_spec.space.n
    net = nn.Sequential(nn.Linear(obs_dim, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(), nn.Linear(64, num_actions))
    body = TensorDictModule(net, in_keys=["observation"], out_keys=["logits"])
    return ProbabilisticActor(body, in_keys=["logits"], out_keys=["action"],
                              distribution_class=torch.distributions.Categorical, return_log_prob=True)


def run(task: str, aggregation: str, seed: int, args: argparse.Namespace) -> list[tuple[int, float]]:
    """One training run; returns [(env steps, greedy return)] after each iteration (and at 0)."""
    B, max_steps = args.group_size * args.num_groups, MAX_STEPS.get(task, 500)
    env, eval_env = make_env(task, B), make_env(task, 8)
    torch.manual_seed(seed)  # same initial weights for every aggregation of this seed
    actor = make_actor(env)
    rollouts = GroupRollout(env, actor, group_size=args.group_size, max_steps=max_steps, seed=seed * 10**5)
    advantage = GroupAdvantage(group_size=args.group_size)
    loss = GRPOLoss(actor, kl_to_ref_coeff=args.beta, aggregation=aggregation, clip_epsilon=0.2)
    optim = torch.optim.Adam(loss.parameters(), lr=args.lr)

    def greedy_return() -> float:
        data = group_rollout(eval_env, actor, torch.arange(8), group_size=1, max_steps=max_steps, seed=EVAL_SEED,
                             exploration_type=ExplorationType.DETERMINISTIC)
        return float(data["episode_return"][:, 0].mean())

    curve = [(0, greedy_return())]
    for _ in range(args.iters):
        batch = advantage(rollouts.rollout())
        loss.compute_ref_log_prob(batch)  # one reference forward per batch, not one per epoch
        for _ in range(args.epochs):  # mu full-batch gradient steps on the same batch
            out = loss(batch)
            optim.zero_grad()
            sum(v for k, v in out.items() if k.startswith("loss_")).backward()
            optim.step()
        curve.append((rollouts.env_steps, greedy_return()))
    env.close()
    eval_env.close()
    return curve


def summarise(results: dict) -> dict:
    """Per task and aggregation: mean and standard error over seeds of the curve statistics."""
    table: dict[str, dict[str, dict]] = {}
    for task, per_agg in results.items():
        table[task] = {}
        for agg, per_seed in per_agg.items():
            stats = {"final": [], "last3": [], "auc": [], "max_drop": []}
            for curve in per_seed.values():
                r = np.array([v for _, v in curve])
                stats["final"].append(r[-1])
                stats["last3"].append(r[-3:].mean())
                stats["auc"].append(r[1:].mean())
                stats["max_drop"].append(float((np.maximum.accumulate(r) - r).max()))
            n = len(per_seed)
            table[task][agg] = {k: (float(np.mean(v)), float(np.std(v, ddof=1) / np.sqrt(n)) if n > 1 else 0.0)
                                for k, v in stats.items()} | {"seeds": n, "per_seed_final": stats["final"]}
    return table


def print_table(results: dict) -> None:
    table = summarise(results)
    print("| task | aggregation | seeds | final greedy return | last 3 iterations | mean over iterations | "
          "largest drop from best |")
    print("|---|---|---|---|---|---|---|")
    for task, per_agg in table.items():
        for agg, s in per_agg.items():
            cells = " | ".join(f"{s[k][0]:.0f} ± {s[k][1]:.0f}" for k in ("final", "last3", "auc", "max_drop"))
            print(f"| {task} | {agg} | {s['seeds']} | {cells} |")
    # paired differences against step_mean (same seeds, same initial weights and start states)
    for task, per_agg in results.items():
        base = per_agg.get("step_mean", {})
        for agg, per_seed in per_agg.items():
            common = sorted(set(base) & set(per_seed))
            if agg == "step_mean" or len(common) < 2:
                continue
            d = np.array([np.mean([v for _, v in per_seed[s][-3:]]) - np.mean([v for _, v in base[s][-3:]])
                          for s in common])
            print(f"{task}: {agg} - step_mean, last-3 greedy return, paired over {len(common)} seeds: "
                  f"{d.mean():+.0f} ± {d.std(ddof=1) / np.sqrt(len(d)):.0f} (s.e.)")


def plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(results)
    fig, axes = plt.subplots(1, len(tasks), figsize=(6 * len(tasks), 4), squeeze=False)
    colors = dict(zip(AGGREGATIONS, ("tab:blue", "tab:green", "tab:red")))
    for ax, task in zip(axes[0], tasks):
        for agg, per_seed in results[task].items():
            curves = [np.array([v for _, v in c]) for c in per_seed.values()]
            for c in curves:
                ax.plot(c, color=colors.get(agg), alpha=0.2, lw=1)
            ax.plot(np.mean(curves, 0), color=colors.get(agg), lw=2.5, label=f"{agg} (mean of {len(curves)} seeds)")
        ax.set_title(task)
        ax.set_xlabel("iteration")
        ax.set_ylabel("greedy return (8 fixed starts)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print("wrote", path)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", nargs="+", default=["CartPole-v1", "Acrobot-v1"])
    p.add_argument("--aggregations", nargs="+", default=list(AGGREGATIONS), choices=AGGREGATIONS)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    p.add_argument("--iters", type=int, default=10)
    p.add_argument("--group-size", type=int, default=8)
    p.add_argument("--num-groups", type=int, default=8)
    p.add_argument("--epochs", type=int, default=4)
    p.add_argument("--beta", type=float, default=0.04)
    p.add_argument("--lr", type=float, default=3e-3)
    p.add_argument("--out", default="benchmarks/figures/grpo_aggregation")
    p.add_argument("--summary", nargs="+", default=None,
                   help="print the table and plot of saved JSONs (merged into --out when several), then exit")
    args = p.parse_args()
    if args.summary:  # several JSONs (e.g. seeds run in separate processes) are merged into the first name + .merged
        curves: dict = {}
        run_args = json.loads(Path(args.summary[0]).read_text())["args"]  # the runs' settings (seeds differ)
        for path in args.summary:
            for task, per_agg in json.loads(Path(path).read_text())["curves"].items():
                for agg, per_seed in per_agg.items():
                    curves.setdefault(task, {}).setdefault(agg, {}).update(per_seed)
        out = Path(args.out)
        if len(args.summary) > 1:
            out.with_suffix(".json").write_text(json.dumps({"args": run_args, "sources": args.summary,
                                                            "curves": curves}, indent=1))
        print_table(curves)
        plot(curves, out.with_suffix(".png"))
        return
    torch.set_num_threads(1)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict[str, dict[str, list]]] = {t: {a: {} for a in args.aggregations} for t in args.tasks}
    t_start = time.perf_counter()
    for seed in args.seeds:  # seeds outermost: an interrupted study still has every cell
        for task in args.tasks:
            for agg in args.aggregations:
                t0 = time.perf_counter()
                curve = run(task, agg, seed, args)
                results[task][agg][str(seed)] = curve
                print(f"{task} {agg} seed {seed}: {[round(r) for _, r in curve]} ({time.perf_counter() - t0:.0f} s)",
                      flush=True)
                out.with_suffix(".json").write_text(json.dumps(
                    {"args": vars(args), "load_avg": os.getloadavg(), "wall_s": time.perf_counter() - t_start,
                     "curves": results}, indent=1))
    print_table(results)
    plot(results, out.with_suffix(".png"))


if __name__ == "__main__":
    main()
