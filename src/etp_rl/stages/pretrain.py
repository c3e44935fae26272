"""``stage=pretrain``: offline joint pretraining with SAP and MLM (docs/reference.md §6).

Expert trajectories of the training split are rendered once through ``TopoNavEnv`` into self-contained
step observations (``pretrain_data``). Each optimiser step draws a batch of partial trajectories (STOP target
with probability ``stop_prob``) and minimises ``sap_weight * SAP + mlm_weight * MLM`` (MLM: 15 % of the
instruction tokens masked with the 80/10/10 rule, predicted from the DPFT text stream). The checkpoint is chosen
on SAP + MLM accuracy on ``val_split`` (val_seen, not the reported split); the reported split's accuracies
are written at the end.
"""

from __future__ import annotations

import json
import logging
import time
from typing import Any

import torch
from omegaconf import DictConfig
from tqdm.auto import tqdm

from etp_rl.config.pretrain import PretrainSource
from etp_rl.data import load_episodes
from etp_rl.envs.contract import ACTION_MASK, ATTENTION_MASK, EXPERT_ACTION, INPUT_IDS, TASK_ID
from etp_rl.models import ETPPlanner, PrecisionPlanner, updated_by
from etp_rl.objectives.pretrain import mask_tokens, mlm_loss, sap_loss
from etp_rl.runtime import MetricsLogger, make_optimizer, make_scheduler, plot_curves, read_jsonl
from etp_rl.stages.checkpoints import StageCheckpoints, resume_or_init
from etp_rl.stages.common import build_env, build_planner, load_planner_weights, start_run
from etp_rl.stages.pretrain_data import ExpertSteps, MixedSteps, collect_expert_steps, shuffle_instructions

__all__ = ["run", "pretrain_losses", "validate", "source_steps", "validation_source", "report"]

log = logging.getLogger(__name__)

MASK_TOKEN_ID = 103  # bert-base-uncased [MASK]


def pretrain_losses(planner: PrecisionPlanner | ETPPlanner, batch, *, mask_prob: float, generator: torch.Generator
                    ) -> dict[str, torch.Tensor]:
    """SAP and MLM losses and accuracies on a batch of step observations.

    The MLM masks are drawn on the CPU with ``generator`` (the same stream on any device), then the batch goes to
    the planner's device."""
    masked, labels = mask_tokens(batch[INPUT_IDS], batch[ATTENTION_MASK], mask_token_id=MASK_TOKEN_ID,
                                 vocab_size=planner.cfg.vocab_size, mask_prob=mask_prob, generator=generator)
    net = planner.planner if isinstance(planner, PrecisionPlanner) else planner
    device = next(net.parameters()).device
    batch, masked, labels = batch.to(device), masked.to(device), labels.to(device)
    logits = planner(batch)
    sap, sap_acc = sap_loss(logits, batch[ACTION_MASK], batch[EXPERT_ACTION])
    mlm_logits = planner.mlm_logits(masked, batch[ATTENTION_MASK], batch[TASK_ID], obs=batch,
                                    positions=labels != -100)
    mlm, mlm_acc = mlm_loss(mlm_logits, labels[labels != -100])
    return {"sap": sap, "sap_acc": sap_acc, "mlm": mlm, "mlm_acc": mlm_acc}


@torch.no_grad()
def validate(planner: PrecisionPlanner | ETPPlanner, data: ExpertSteps, *, mask_prob: float, batch_size: int = 64) -> dict[str, float]:
    """SAP accuracy over every step and MLM accuracy with a fixed masking seed (deterministic, eval mode)."""
    was = planner.training
    planner.eval()
    g = torch.Generator().manual_seed(1234)
    n, sap_hits, mlm_hits, mlm_n = len(data), 0.0, 0.0, 0
    for i in range(0, n, batch_size):
        b = data.steps[i:i + batch_size]
        out = pretrain_losses(planner, b, mask_prob=mask_prob, generator=g)
        sap_hits += float(out["sap_acc"]) * b.shape[0]
        k = int((b[ATTENTION_MASK].sum(-1) > 2).sum())
        mlm_hits += float(out["mlm_acc"]) * k
        mlm_n += k
    planner.train(was)
    return {"sap_acc": sap_hits / max(n, 1), "mlm_acc": mlm_hits / max(mlm_n, 1)}


def report(cfg: DictConfig, planner: ETPPlanner, checkpoint) -> dict[str, float]:
    """SAP / MLM accuracy of ``checkpoint`` on ``pretrain.report_split`` (true and shuffled instructions)."""
    p = cfg.pretrain
    load_planner_weights(planner, checkpoint)
    planner = PrecisionPlanner(planner)  # bf16 / text-cache settings of cfg.model
    data, _ = source_steps(cfg, validation_source(p.sources[0]), p.report_split, p.report_samples)
    v = validate(planner, data, mask_prob=p.mask_prob)
    v_shuf = validate(planner, shuffle_instructions(data, seed=int(cfg.seed)), mask_prob=p.mask_prob)
    s = p.report_split
    return {f"{s}/sap_acc": v["sap_acc"], f"{s}/mlm_acc": v["mlm_acc"], f"{s}/sap_acc_shuffled_text": v_shuf["sap_acc"],
            f"{s}/num_steps": len(data), f"{s}/num_trajectories": data.num_traj}


def source_steps(cfg: DictConfig, source: Any, split: str, num_episodes: int) -> tuple[ExpertSteps, Any]:
    """Render ``source``'s expert trajectories on ``split`` (its own file, or the world's ``source.name`` family).

    RxR-style sources follow their reference path (``expert.mode=rxr``), the others the shortest path.
    """
    overrides: dict[str, Any] = {}
    episodes = None
    if source.path:
        episodes = load_episodes(source.path).episodes
    else:
        overrides["dataset"] = source.name
    if source.task_id == 2:
        overrides["expert"] = {"mode": "rxr"}
    env = build_env(cfg, split=split, num_envs=16, schedule="sequential", seed=int(cfg.seed),
                    max_episodes=num_episodes, episodes=episodes, **overrides)
    steps = collect_expert_steps(env, desc=f"expert steps ({source.name}, {split})")
    steps.steps[TASK_ID] = torch.full_like(steps.steps[TASK_ID], int(source.task_id))
    return steps, env


def validation_source(source: Any) -> Any:
    """The source whose ``val_split`` episodes select the checkpoint: ``source`` itself when it is a world family,
    else the world's own family of its task id (rxr for 2, r2r otherwise): a source *file* (speaker / annotation
    output over the training houses) holds no validation split, and scoring it would score training data."""
    if not source.path:
        return source
    return PretrainSource(name="rxr" if int(source.task_id) == 2 else "r2r", task_id=int(source.task_id))


def run(cfg: DictConfig) -> dict[str, Any]:
    ctx = start_run(cfg)
    p = cfg.pretrain
    # --- offline data: expert trajectories of every source rendered once
    parts = []
    for src in p.sources:
        n = src.max_episodes if src.max_episodes > 0 else p.num_collect_episodes
        steps, env = source_steps(cfg, src, "train", n)
        parts.append((steps, src.weight))
        log.info("source %s (task %d): %d steps / %d trajectories", src.name, src.task_id, len(steps), steps.num_traj)
    train = MixedSteps(parts)
    val, _ = source_steps(cfg, validation_source(p.sources[0]), p.val_split, p.val_samples)
    val_shuffled = shuffle_instructions(val, seed=int(cfg.seed))  # SAP here ~= SAP on val: the text is ignored
    log.info("pretraining data: %d train steps / %d trajectories; %d %s steps", len(train), train.num_traj,
             len(val), p.val_split)
    # --- planner, optimiser
    planner = build_planner(cfg, env)
    ckpt = resume_or_init(ctx, cfg, planner)
    o = p.optim
    optimizer = make_optimizer(planner, lr=o.lr, weight_decay=o.weight_decay, betas=tuple(o.betas),
                               fused=o.fused, lr_scale=dict(o.lr_scale))
    fast = PrecisionPlanner(planner)  # bf16 / text-cache settings of cfg.model
    scheduler = make_scheduler(optimizer, warmup_steps=o.warmup_steps, total_steps=p.num_steps, decay=o.decay,
                               min_lr_ratio=o.min_lr_ratio)
    gen = torch.Generator().manual_seed(int(cfg.seed))
    checkpoints = StageCheckpoints(ctx, "pretrain", model=planner, optimizer=optimizer, scheduler=scheduler, gen=gen)
    start = checkpoints.restore(ckpt)  # exact resume (None: fresh start)
    logger = MetricsLogger(ctx.run_dir, resume_from=start - 1 if ckpt is not None else None, sinks=ctx.trackers)

    bar = tqdm(range(start, p.num_steps), desc="pretrain", initial=start, total=p.num_steps, dynamic_ncols=True)
    for it in bar:
        t0 = time.perf_counter()
        planner.train()
        batch = train.sample_batch(p.batch_size, stop_prob=p.stop_prob, generator=gen)
        out = pretrain_losses(fast, batch, mask_prob=p.mask_prob, generator=gen)
        loss = p.sap_weight * out["sap"] + p.mlm_weight * out["mlm"]
        optimizer.zero_grad()
        loss.backward()
        if o.max_grad_norm:
            torch.nn.utils.clip_grad_norm_(planner.parameters(), o.max_grad_norm)
        optimizer.step()
        fast.invalidate(updated_by(optimizer))
        scheduler.step()
        row = {"iteration": it, "train/loss": loss.item(), "train/sap_loss": out["sap"].item(),
               "train/mlm_loss": out["mlm"].item(), "train/sap_acc": float(out["sap_acc"]),
               "train/mlm_acc": float(out["mlm_acc"]), "train/lr": scheduler.get_last_lr()[0],
               "time/iter_s": time.perf_counter() - t0}
        last = it + 1 == p.num_steps
        if (it + 1) % p.val_every == 0 or last:
            v = validate(fast, val, mask_prob=p.mask_prob)
            score = v["sap_acc"] + v["mlm_acc"]
            v_shuf = validate(fast, val_shuffled, mask_prob=p.mask_prob)
            row |= {"val/sap_acc": v["sap_acc"], "val/mlm_acc": v["mlm_acc"], "val/score": score,
                    "val/sap_acc_shuffled_text": v_shuf["sap_acc"]}
            checkpoints.save(it + 1, score)  # ckpt_<it+1>.pt, and best.pt on a new best
            bar.set_postfix(sap=f"{v['sap_acc']:.2f}", mlm=f"{v['mlm_acc']:.2f}")
        logger.log(row)
    rows = read_jsonl(logger.jsonl)
    plot_curves(rows, ["train/sap_loss", "train/mlm_loss", ("val/sap_acc", "val/sap_acc_shuffled_text"), "val/mlm_acc"],
                ctx.run_dir / "curves.png", title="Pretraining (SAP + MLM)")
    summary = {"best_val_score": checkpoints.best, "run_dir": str(ctx.run_dir)}
    if p.report_split:
        summary |= report(cfg, planner, ctx.run_dir / "checkpoints" / "best.pt")
        log.info("best checkpoint on %s: %s", p.report_split, summary)
    (ctx.run_dir / "pretrain_summary.json").write_text(json.dumps(summary, indent=2))
    return summary
