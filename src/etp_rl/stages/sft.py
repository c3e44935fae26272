"""``stage=sft``: online DAgger supervised fine-tuning (docs/reference.md §7).

One iteration = every env slot plays one fresh episode (the collector resets at each iteration), executing the
expert's action with probability p = p0^(floor(it/interval)+1) (0 once <= floor) and the planner's sample
otherwise; the loss is cross-entropy to ``expert_action`` at every visited step; one optimiser step.
Every ``eval_every`` iterations the planner is evaluated greedily on the selection split and the best
checkpoint (SR + SPL, or nDTW + SDTW) is kept as ``checkpoints/best.pt``.
"""

from __future__ import annotations

import functools
import logging
import time
from typing import Any

import torch
from omegaconf import DictConfig
from torchrl.envs.utils import ExplorationType
from torchrl.weight_update import SharedMemWeightSyncScheme
from tqdm.auto import tqdm

from etp_rl.collectors.dagger import make_dagger_collector, teacher_ratio
from etp_rl.models import PrecisionPlanner, make_actor, updated_by
from etp_rl.objectives.dagger import DAggerLoss
from etp_rl.runtime import MetricsLogger, make_optimizer, make_scheduler, plot_curves, read_jsonl
from etp_rl.runtime.device import collector_device_kwargs
from etp_rl.runtime.distributed import average_gradients, broadcast_module, shard
from etp_rl.stages.checkpoints import StageCheckpoints, evaluate_and_checkpoint, resume_or_init
from etp_rl.stages.common import NullLogger, build_env, build_planner, feature_cache_stats, start_run

__all__ = ["run"]

log = logging.getLogger(__name__)


def run(cfg: DictConfig) -> dict[str, Any]:
    ctx = start_run(cfg)
    s = cfg.sft
    # --- env, planner, loss, optimiser
    num_envs = shard(s.num_envs, "sft.num_envs")  # the global batch is fixed; each rank plays its share
    env = build_env(cfg, split="train", num_envs=num_envs, subset=s.train_subset, schedule="shuffle",
                    seed=int(cfg.seed), worker_id=ctx.rank, num_workers=ctx.world_size)
    eval_env = build_env(cfg, split=s.eval_split, num_envs=s.num_envs, schedule="sequential", back_algo="control",
                         seed=int(cfg.seed), max_episodes=s.eval_episodes) if ctx.is_main else None
    planner = build_planner(cfg, env)
    ckpt = resume_or_init(ctx, cfg, planner)
    broadcast_module(planner)
    fast = PrecisionPlanner(planner)  # bf16 / text-cache settings of cfg.model
    actor = make_actor(fast)
    loss_fn = DAggerLoss(actor)
    o = s.optim
    optimizer = make_optimizer(planner, lr=o.lr, weight_decay=o.weight_decay, betas=tuple(o.betas),
                               fused=o.fused, lr_scale=dict(o.lr_scale))
    scheduler = make_scheduler(optimizer, warmup_steps=o.warmup_steps, total_steps=s.num_iters, decay=o.decay,
                               min_lr_ratio=o.min_lr_ratio)
    student = s.student_action
    frames = num_envs * env.max_steps
    k = int(s.num_collectors)
    if k > 1:  # worker processes, each with its share of the slots and of the split
        if num_envs % k:
            raise ValueError(f"sft.num_envs={num_envs} (per rank) must be a multiple of sft.num_collectors={k}")
        per = num_envs // k
        make = functools.partial(build_env, cfg, split="train", num_envs=per, subset=s.train_subset,
                                 schedule="shuffle", seed=int(cfg.seed))
        source = [make] * k
        kwargs = {"num_collectors": k, "sync": True, "cat_results": "stack",
                  "create_env_kwargs": [{"worker_id": ctx.rank * k + w, "num_workers": ctx.world_size * k}
                                        for w in range(k)],
                  "weight_sync_schemes": {"policy": SharedMemWeightSyncScheme(atomic=True)}}
    else:
        source, kwargs = env, {}
    kwargs |= collector_device_kwargs(ctx.device, env.device)  # observations cross once per step, in the collector
    explore = ExplorationType.RANDOM if student == "sample" else ExplorationType.DETERMINISTIC
    ray = s.collector == "ray"  # local | ray, checked with the config (config/validation.py)
    if ray:  # TorchRL's RayCollector: the same env factory and mixing policy on Ray actors (docs/scale.md)
        from etp_rl.stages.sft_ray import ray_dagger_collector  # noqa: PLC0415

        collector, mixer = ray_dagger_collector(
            cfg, ctx, actor, frames=frames, total_frames=frames * max(s.num_iters, 1), build_env=build_env,
            reset_at_each_iter=True, exploration_type=explore, **collector_device_kwargs(ctx.device, env.device))
    else:
        collector, mixer = make_dagger_collector(
            source, actor, frames_per_batch=frames, total_frames=frames * max(s.num_iters, 1),
            reset_at_each_iter=True, exploration_type=explore, **kwargs)
    checkpoints = StageCheckpoints(ctx, "sft", model=planner, optimizer=optimizer, scheduler=scheduler,
                                   env_state=env)
    start = checkpoints.restore(ckpt)  # exact resume (None: fresh start)
    logger = (MetricsLogger(ctx.run_dir, resume_from=start - 1 if ckpt is not None else None, sinks=ctx.trackers)
              if ctx.is_main
              else NullLogger())

    bar = tqdm(range(start, s.num_iters), desc="sft", initial=start, total=s.num_iters, dynamic_ncols=True,
               disable=not ctx.is_main)
    it_data = iter(collector)
    for it in bar:
        t0 = time.perf_counter()
        # --- collect: one episode per slot, expert with probability beta
        beta = teacher_ratio(it, initial=s.teacher_initial, decay_interval=s.teacher_decay_interval,
                             floor=s.teacher_floor, minimum=s.teacher_min)
        mixer.set_beta(beta)
        if k > 1 or ray:  # worker / remote copies get this beta and the last step's weights before collecting
            collector.update_policy_weights_()
        planner.train()
        batch = next(it_data)  # [B, T] self-contained steps, each with its expert label
        t_collect = time.perf_counter() - t0
        # --- update
        out = loss_fn(batch.reshape(-1))
        optimizer.zero_grad()
        out["loss_bc"].backward()
        average_gradients(planner.parameters())
        if o.max_grad_norm:
            torch.nn.utils.clip_grad_norm_(planner.parameters(), o.max_grad_norm)
        optimizer.step()
        fast.invalidate(updated_by(optimizer))
        scheduler.step()
        done = batch["next", "done"].squeeze(-1)
        row = {"iteration": it, "train/loss_bc": out["loss_bc"].item(), "train/expert_agreement": out["accuracy"].item(),
               "train/teacher_ratio": beta, "train/lr": scheduler.get_last_lr()[0],
               "train/episodes": int(done.sum()),
               "train/success": float(batch["next", "metrics", "success"][done].mean()) if done.any() else None,
               "train/reward": float(batch["next", "reward"].squeeze(-1)[done].mean()) if done.any() else None,
               "time/collect_s": t_collect, "time/iter_s": time.perf_counter() - t0,
               **(feature_cache_stats(env, "env") if source is env and not ray else {})}  # worker envs: unseen
        # --- evaluate + checkpoint
        last = it + 1 == s.num_iters
        if ctx.is_main and ((it + 1) % s.eval_every == 0 or last):
            row |= evaluate_and_checkpoint(checkpoints, it + 1, eval_env, actor, s.select_metric)
            row |= feature_cache_stats(eval_env, "eval")
            bar.set_postfix(sr=f"{row['eval/success']:.2f}", spl=f"{row['eval/spl']:.2f}",
                            best=f"{checkpoints.best:.2f}")
        logger.log(row)
    collector.shutdown()
    if not ctx.is_main:
        return {"best_score": checkpoints.best, "run_dir": str(ctx.run_dir)}
    rows = read_jsonl(logger.jsonl)
    plot_curves(rows, ["train/loss_bc", "train/expert_agreement", "train/teacher_ratio", "train/success",
                       "eval/success", "eval/spl"], ctx.run_dir / "curves.png", title="DAgger SFT")
    return {"best_score": checkpoints.best, "run_dir": str(ctx.run_dir)}
