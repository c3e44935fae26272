"""The checkpoints of a training stage: one writer for every stage, resume past unreadable files, and the
evaluate-and-checkpoint step of the online stages.

Layout of ``checkpoints/ckpt_<iteration>.pt`` and ``checkpoints/best.pt`` (one dict, the same for every stage)::

    stage, iteration (the next one to run), best_score, model_cfg, rng (python / numpy / torch), model,
    + the stage's own state, by name: optimizer, scheduler, env_state, loss, gen, ...

Only the newest ``keep_checkpoints`` ``ckpt_*.pt`` files are kept beside ``best.pt``; only rank 0 writes.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig
from tensordict.nn import TensorDictModuleBase
from torch import nn

from etp_rl.config.sft import SCORE_METRIC
from etp_rl.envs import TopoNavEnv
from etp_rl.runtime import (
    CheckpointError, iteration_checkpoints, load_checkpoint, prune_checkpoints, rng_state, save_checkpoint,
    set_rng_state,
)
from etp_rl.stages.common import RunContext, evaluate, load_planner_weights, selection_score

__all__ = ["StageCheckpoints", "resume_or_init", "evaluate_and_checkpoint"]

log = logging.getLogger(__name__)


class StageCheckpoints:
    """Writes and restores a stage's checkpoints (module docstring: layout and retention).

    Args:
        ctx: the run (folder, rank, ``keep_checkpoints``).
        stage: the stage name stored in every checkpoint.
        model: the planner (its ``cfg`` is stored as ``model_cfg``).
        **state: the stage's other state, by checkpoint key: objects with ``state_dict`` / ``load_state_dict``
            (optimizer, scheduler, env, loss) or a ``torch.Generator``.
    """

    def __init__(self, ctx: RunContext, stage: str, *, model: nn.Module, **state: Any) -> None:
        self.dir = ctx.run_dir / "checkpoints"
        self.stage, self.keep_last, self.writer = stage, ctx.keep_checkpoints, ctx.is_main
        self.model, self.state = model, state
        self.best = float("-inf")

    def payload(self, iteration: int) -> dict[str, Any]:
        cfg = getattr(self.model, "cfg", None)
        out = {"stage": self.stage, "iteration": iteration, "best_score": self.best,
               "model_cfg": dict(cfg.__dict__) if cfg is not None else None, "rng": rng_state(),
               "model": self.model.state_dict()}
        for name, obj in self.state.items():
            out[name] = obj.get_state() if isinstance(obj, torch.Generator) else obj.state_dict()
        return out

    def save(self, iteration: int, score: float, *, always_best: bool = False) -> bool:
        """Write ``ckpt_<iteration>.pt`` (and ``best.pt`` when ``score`` beats the best so far, or always with
        ``always_best``: then ``best`` is the newest checkpoint's score), then drop the old ``ckpt_*.pt``.
        Returns whether ``best.pt`` was written."""
        improved = always_best or score > self.best
        if improved:
            self.best = score
        if self.writer:
            payload = self.payload(iteration)
            if improved:
                save_checkpoint(self.dir / "best.pt", payload)
            save_checkpoint(self.dir / f"ckpt_{iteration}.pt", payload)
            prune_checkpoints(self.dir, self.keep_last)
        return improved

    def restore(self, ckpt: dict[str, Any] | None) -> int:
        """Load the stage's state, the global RNG and the best score from ``ckpt`` (the model is loaded by
        ``resume_or_init``); returns the iteration to continue from (0 without a checkpoint)."""
        if ckpt is None:
            return 0
        for name, obj in self.state.items():
            value = _upgrade_env_state(ckpt[name]) if isinstance(obj, TopoNavEnv) else ckpt[name]
            if isinstance(obj, torch.Generator):
                obj.set_state(value)
            else:
                obj.load_state_dict(value)
        set_rng_state(ckpt["rng"])
        self.best = ckpt["best_score"]
        return ckpt["iteration"]


def _upgrade_env_state(state: dict[str, Any]) -> dict[str, Any]:
    """Checkpoints written before ``TopoNavEnv.state_dict`` stored the scheduler's fields flat."""
    if "scheduler" in state:
        return state
    keys = ("order", "pos", "counter", "slot_resets", "group_draws")
    return {"gen": state["gen"], "scheduler": {"gen": state["sched_gen"], **{k: state[k] for k in keys}}}


def resume_or_init(ctx: RunContext, cfg: DictConfig, planner: nn.Module) -> dict[str, Any] | None:
    """On ``resume=true`` return this run's newest readable checkpoint (its model loaded into ``planner``); an
    unreadable one is renamed ``*.corrupt`` with a warning and the previous one is used. Otherwise load the
    ``init_from`` weights (if any) and return None."""
    if ctx.resume:
        for path in iteration_checkpoints(ctx.run_dir / "checkpoints"):
            try:
                ckpt = load_checkpoint(path)
            except CheckpointError as err:
                log.warning("%s: falling back to the previous checkpoint", err)
                if ctx.is_main:
                    _set_aside(path)
                continue
            planner.load_state_dict(ckpt["model"])
            log.info("resuming %s from %s (iteration %d)", cfg.stage.name, path, ckpt["iteration"])
            return ckpt
        log.warning("resume=true but %s holds no readable checkpoint: starting from scratch", ctx.run_dir)
    if cfg.get("init_from"):
        load_planner_weights(planner, cfg.init_from)
    return None


def _set_aside(path: Path) -> None:
    try:
        os.replace(path, path.with_name(path.name + ".corrupt"))
    except FileNotFoundError:
        pass


def evaluate_and_checkpoint(checkpoints: StageCheckpoints, iteration: int, eval_env: TopoNavEnv,
                            policy: TensorDictModuleBase, select_metric: str) -> dict[str, float]:
    """Evaluate ``policy`` greedily on every episode of ``eval_env``, score it with ``select_metric`` and
    checkpoint ``iteration`` (``best.pt`` on a new best); returns the ``eval/*`` log entries.

    ``"last"`` selects nothing: ``best.pt`` is always the newest checkpoint, and ``eval/score`` is still the
    default SR + SPL, so that logs and sweep tables compare across selection settings."""
    summary, _ = evaluate(eval_env, policy, progress=False)
    last = select_metric == "last"
    score = selection_score(summary, SCORE_METRIC if last else select_metric)
    checkpoints.save(iteration, score, always_best=last)
    return {f"eval/{k}": v for k, v in summary.items()} | {"eval/score": score}
