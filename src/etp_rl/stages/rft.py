"""``stage=rft``: online GRPO reinforcement fine-tuning (docs/reference.md §8).

One iteration: ``num_groups`` episodes from the RFT part of the training split (disjoint from SFT's 90 %),
each played ``group_size`` times in one batch (TopoNavEnv group mode); group-normalised episode rewards become
advantages; ``update_epochs`` passes of ``GRPOLoss`` (clipped ratio + KL to the frozen SFT reference); one
optimiser step per pass. Reward is logged next to validation SR/SPL, so a rising reward can be checked against
a better agent.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf
from tqdm.auto import tqdm

from etp_rl.collectors import group_rollout
from etp_rl.models import PrecisionPlanner, freeze, make_actor, updated_by
from etp_rl.objectives import GroupAdvantage, GRPOLoss
from etp_rl.runtime import MetricsLogger, make_optimizer, make_scheduler, plot_curves, read_jsonl
from etp_rl.runtime.distributed import average_gradients, broadcast_module, shard
from etp_rl.stages.checkpoints import StageCheckpoints, evaluate_and_checkpoint, resume_or_init
from etp_rl.stages.common import NullLogger, build_env, build_planner, feature_cache_stats, start_run

__all__ = ["run", "temperature_at"]

log = logging.getLogger(__name__)


def temperature_at(it: int, num_iters: int, start: float, end: float | None) -> float:
    """Sampling temperature of iteration ``it`` (0-based): ``start`` throughout, or linear from ``start`` at the
    first iteration to ``end`` at the last."""
    if end is None or num_iters == 1:
        return start
    return start + (end - start) * it / (num_iters - 1)


def run(cfg: DictConfig) -> dict[str, Any]:
    ctx = start_run(cfg)
    r = cfg.rft
    G = r.group_size
    if not cfg.get("init_from") and not ctx.resume:
        log.warning("rft without init_from: the reference policy is the random initialisation")
    # --- env (group mode), planner, reference, loss, optimiser
    num_groups = shard(r.num_groups, "rft.num_groups")  # global groups fixed, G unchanged, split across ranks
    env = build_env(cfg, split="train", num_envs=G * num_groups, subset=r.train_subset, schedule="shuffle",
                    group_size=G, seed=int(cfg.seed), worker_id=ctx.rank, num_workers=ctx.world_size,
                    expert={"enabled": False})  # GRPO never reads expert_action: skip the expert
    eval_env = build_env(cfg, split=r.eval_split, num_envs=min(16, G * r.num_groups), schedule="sequential",
                         back_algo="control", seed=int(cfg.seed), max_episodes=r.eval_episodes) if ctx.is_main else None
    planner = build_planner(cfg, env)
    ckpt = resume_or_init(ctx, cfg, planner)
    broadcast_module(planner)
    freeze(planner, trainable=list(r.trainable), dropout_in_frozen=r.dropout_in_frozen)
    fast = PrecisionPlanner(planner)  # bf16 / text-cache settings of cfg.model
    actor = make_actor(fast, temperature=r.temperature, dropout_in_sampling=r.dropout_in_sampling)
    loss_fn = GRPOLoss(actor, **OmegaConf.to_container(r.loss, resolve=True))  # reference = actor now (SFT)
    advantage = GroupAdvantage(**OmegaConf.to_container(r.advantage, resolve=True), group_size=G)
    o = r.optim
    optimizer = make_optimizer(planner, lr=o.lr, weight_decay=o.weight_decay, betas=tuple(o.betas),
                               fused=o.fused, lr_scale=dict(o.lr_scale))
    scheduler = make_scheduler(optimizer, warmup_steps=o.warmup_steps, total_steps=r.num_iters, decay=o.decay,
                               min_lr_ratio=o.min_lr_ratio)
    checkpoints = StageCheckpoints(ctx, "rft", model=planner, loss=loss_fn, optimizer=optimizer, scheduler=scheduler,
                                   env_state=env)
    start = checkpoints.restore(ckpt)  # exact resume, the frozen reference included (None: fresh start)
    logger = (MetricsLogger(ctx.run_dir, resume_from=start - 1 if ckpt is not None else None, sinks=ctx.trackers)
              if ctx.is_main
              else NullLogger())
    trainable = [p for p in planner.parameters() if p.requires_grad]

    bar = tqdm(range(start, r.num_iters), desc="rft", initial=start, total=r.num_iters, dynamic_ncols=True,
               disable=not ctx.is_main)
    for it in bar:
        t0 = time.perf_counter()
        actor[0].temperature = temperature_at(it, r.num_iters, r.temperature, r.temperature_end)  # PlannerPolicy
        # --- collect: G rollouts of each episode, in one batch [B = groups*G, T]
        planner.train()
        group_ids = torch.arange(it * r.num_groups, (it + 1) * r.num_groups)[ctx.rank * num_groups:][:num_groups]
        batch = group_rollout(env, actor, group_ids, group_size=G, max_steps=env.max_steps + 1,
                              storing_device=ctx.device)  # [B, T] on the learner's device
        t_collect = time.perf_counter() - t0
        # --- advantages: (R - mean_G) / (std_G + eps), broadcast to every step
        batch = advantage(batch)
        # --- update: mu passes; reference semantics: one loss per rollout index s, summed (or averaged) over s
        stats = []
        # (joint_update: the whole batch in one call; with trajectory_mean it is the mean of the G per-s losses)
        chunks = [slice(None)] if r.joint_update else [slice(s, None, G) for s in range(G)]
        scale = (1 / len(chunks) if r.rollout_grad_reduce == "mean"
                 else G / len(chunks))  # "sum" over the G rollout indices
        for _ in range(r.update_epochs):
            optimizer.zero_grad()
            for chunk in chunks:
                out = loss_fn(batch[chunk])
                loss = sum(v for k, v in out.items() if k.startswith("loss_"))
                (loss * scale).backward()
                stats.append(out.detach())
            average_gradients(trainable)
            grad_norm = (torch.nn.utils.clip_grad_norm_(trainable, o.max_grad_norm) if o.max_grad_norm
                         else torch.tensor(float("nan")))
            optimizer.step()
            fast.invalidate(updated_by(optimizer))
        scheduler.step()
        # --- log
        valid = batch["collector", "mask"]
        done = batch["next", "done"].squeeze(-1) & valid
        ret = batch["episode_return"][:, 0, 0]
        mean_stat = {k: float(torch.stack([s_[k] for s_ in stats]).float().mean()) for k in stats[0].keys()}
        row = {"iteration": it, "train/reward": float(ret.mean()), "train/reward_std": float(ret.std()),
               "train/success": float(batch["next", "metrics", "success"][done].mean()),
               "train/spl": float(batch["next", "metrics", "spl"][done].mean()),
               "train/frac_reward_zero_std": float(advantage.frac_reward_zero_std),
               "train/grad_norm": float(grad_norm), "train/lr": scheduler.get_last_lr()[0],
               "train/temperature": actor[0].temperature,
               "train/steps": int(valid.sum()), "time/collect_s": t_collect, "time/iter_s": time.perf_counter() - t0,
               **{f"train/{k}": v for k, v in mean_stat.items()}, **feature_cache_stats(env, "env")}
        # --- evaluate + checkpoint
        last = it + 1 == r.num_iters
        if ctx.is_main and ((it + 1) % r.eval_every == 0 or last):
            row |= evaluate_and_checkpoint(checkpoints, it + 1, eval_env, actor, r.select_metric)
            row |= feature_cache_stats(eval_env, "eval")
            bar.set_postfix(R=f"{row['train/reward']:.2f}", sr=f"{row['eval/success']:.2f}",
                            best=f"{checkpoints.best:.2f}")
        logger.log(row)
    if not ctx.is_main:
        return {"best_score": checkpoints.best, "run_dir": str(ctx.run_dir)}
    rows = read_jsonl(logger.jsonl)
    plot_curves(rows, ["train/reward", "train/success", "eval/success", "eval/spl", "train/clip_fraction",
                       "train/kl_to_ref"], ctx.run_dir / "curves.png", title="GRPO RFT")
    return {"best_score": checkpoints.best, "run_dir": str(ctx.run_dir)}
