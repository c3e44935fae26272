"""``stage=eval``: evaluate a checkpoint (or a trivial policy) on a split, every episode exactly once.

Writes into the run folder: ``episodes.jsonl`` (one row per episode, appended as episodes finish, so a killed
evaluation resumes with ``resume=true`` without redoing them), ``metrics.json`` and ``metrics.md`` (NE, OSR,
SR, SPL, nDTW, SDTW, ...), ``info.json`` (world, split, policy, checkpoint, episode cap, seed: written first, so
a resume with another checkpoint, split or policy is refused), top-down pictures of the first episodes (house
world), ``trace.jsonl`` (per-step records, ``eval.trace``) and ``report.html`` (``eval.report``, ``etp_rl.report``).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from etp_rl.config.validation import ConfigError
from etp_rl.models import PrecisionPlanner, make_actor
from etp_rl.models.baselines import make_baseline
from etp_rl.report import TraceWriter, write_report
from etp_rl.runtime import read_jsonl
from etp_rl.stages.common import (
    aggregate_rows, build_env, build_planner, derangement, evaluate, load_planner_weights, start_run,
)

__all__ = ["run", "evaluate_checkpoint", "metrics_table"]

log = logging.getLogger(__name__)

TABLE_KEYS = (("NE", "distance_to_goal"), ("OSR", "oracle_success"), ("SR", "success"), ("SPL", "spl"),
              ("nDTW", "ndtw"), ("SDTW", "sdtw"), ("TL", "path_length"), ("steps", "num_steps"))


def metrics_table(rows: dict[str, dict[str, float]]) -> str:
    """Markdown table, one line per named result (``{name: summary}``)."""
    head = "| | " + " | ".join(k for k, _ in TABLE_KEYS) + " | episodes |\n"
    head += "|---" * (len(TABLE_KEYS) + 2) + "|\n"
    lines = [f"| {name} | " + " | ".join(f"{s[m]:.3f}" for _, m in TABLE_KEYS) + f" | {int(s['num_episodes'])} |"
             for name, s in rows.items()]
    return head + "\n".join(lines) + "\n"


def _shuffled_instructions(env) -> None:
    """Give each episode another episode's instruction (a derangement; seeded), in place."""
    E = env.episodes
    src = derangement(len(E), seed=0)
    for k in ("input_ids", "attention_mask", "task_id"):
        setattr(E, k, getattr(E, k)[src].clone())


def _identity(cfg: DictConfig, ckpt: dict[str, Any] | None) -> dict[str, Any]:
    """What the rows of ``episodes.jsonl`` depend on; a resumed evaluation must match it key for key."""
    e = cfg.eval
    return {"world": cfg.env.get("world"), "env": cfg.env.name, "dataset": cfg.env.get("dataset"), "split": e.split,
            "policy": e.policy, "checkpoint": str(Path(cfg.init_from).resolve()) if ckpt is not None else None,
            "checkpoint_stage": ckpt.get("stage") if ckpt else None,
            "checkpoint_iteration": ckpt.get("iteration") if ckpt else None,
            "shuffle_instructions": bool(e.shuffle_instructions), "num_episodes_cap": int(e.num_episodes),
            "seed": int(cfg.seed)}


def _check_resumable(run_dir: Path, identity: dict[str, Any], num_done: int) -> None:
    """Refuse to add rows to an ``episodes.jsonl`` written by another evaluation (``info.json`` says which)."""
    info_file = run_dir / "info.json"
    if not info_file.is_file():
        if num_done:
            log.warning("%s: no info.json beside %d episode rows, so the resumed evaluation cannot be checked "
                        "against them", run_dir, num_done)
        return
    old = json.loads(info_file.read_text())
    if old.get("checkpoint") == "None":  # written as str(None) for baselines before
        old["checkpoint"] = None
    if old.get("checkpoint") and old.get("policy") == "planner":
        old["checkpoint"] = str(Path(old["checkpoint"]).resolve())
    diff = [f"{k}: {old[k]!r} before, {v!r} now" for k, v in identity.items() if k in old and old[k] != v]
    if diff:
        raise ConfigError(f"resume=true in {run_dir}: its episodes.jsonl comes from another evaluation ("
                          + "; ".join(diff) + "). Use another run folder, or resume=false to start again.")


def evaluate_checkpoint(cfg: DictConfig, run_dir: Path, *, resume: bool = False) -> dict[str, Any]:
    """Run the evaluation described by ``cfg.eval`` into ``run_dir``; returns the summary.

    With ``resume``, the episodes already in ``episodes.jsonl`` are skipped; ``eval.num_episodes`` caps the split
    before that, so a resumed evaluation covers the same episodes, with the same ``dataset_index``, as one run.
    """
    e = cfg.eval
    out_rows = run_dir / "episodes.jsonl"
    done = read_jsonl(out_rows) if resume else []
    env = build_env(cfg, split=e.split, num_envs=e.num_envs, schedule="sequential", back_algo="control",
                    seed=int(cfg.seed), max_episodes=e.num_episodes)
    if e.shuffle_instructions:
        _shuffled_instructions(env)
    ckpt = None
    if e.policy == "planner":
        if not cfg.get("init_from"):
            raise ValueError("stage=eval with eval.policy=planner needs init_from=<checkpoint file or run folder>")
        planner = build_planner(cfg, env)
        ckpt = load_planner_weights(planner, cfg.init_from)
        policy = make_actor(PrecisionPlanner(planner.eval()))
    else:
        policy = make_baseline(e.policy, seed=int(cfg.seed))
    identity = _identity(cfg, ckpt)
    if resume:
        _check_resumable(run_dir, identity, len(done))
    else:
        out_rows.unlink(missing_ok=True)
    done_ids = {r["episode_id"] for r in done}
    env.scheduler.exclude([i for i, ep in enumerate(env.episodes.episodes) if ep.episode_id in done_ids])
    ids = {ep.episode_id for ep in env.episodes.episodes}
    if any(r["episode_id"] not in ids for r in done):  # beyond the cap: not part of this evaluation
        log.warning("%s: %d episode rows lie outside eval.num_episodes=%d and are not counted", out_rows,
                    sum(r["episode_id"] not in ids for r in done), e.num_episodes)
        done = [r for r in done if r["episode_id"] in ids]
    (run_dir / "info.json").write_text(json.dumps(identity | {"resumed_from": len(done)}, indent=2))
    pictures = run_dir / "pictures"
    drawn = [len(list(pictures.glob("*.png"))) if pictures.exists() else 0]

    def on_episode(row: dict[str, Any], env_) -> None:
        slot = row.pop("_slot")
        with open(out_rows, "a") as f:
            f.write(json.dumps(row) + "\n")
        if drawn[0] < e.num_pictures and hasattr(env_.sim, "house"):
            from etp_rl.sim.house import save_topdown  # noqa: PLC0415  (house world only)

            n = int(env_.recorder.lengths[slot])
            path = env_.recorder.path[slot, :n].numpy()
            ds = row["dataset_index"]
            ref = env_.episodes.ref[ds, : int(env_.episodes.ref_len[ds])].numpy()
            ep = env_.episodes.episodes[ds]
            title = (f"{ep.scene_id} ep {ep.episode_id}: SR {row['success']:.0f}  SPL {row['spl']:.2f}  "
                     f"NE {row['distance_to_goal']:.1f} m")
            save_topdown(pictures / f"episode_{ep.episode_id}.png", env_.sim.house(slot), trajectory=path,
                         reference_path=ref, title=title, instruction=ep.instruction.instruction_text)
            drawn[0] += 1

    tracer = TraceWriter(run_dir, resume=resume) if e.trace else None
    summary, rows = evaluate(env, policy, on_episode=on_episode, trace=tracer, desc=f"eval {e.split}")
    summary = aggregate_rows(done + rows)
    info = identity | {"num_episodes": summary["num_episodes"], "resumed_from": len(done)}
    (run_dir / "info.json").write_text(json.dumps(info, indent=2))
    (run_dir / "metrics.json").write_text(json.dumps(summary, indent=2))
    (run_dir / "metrics.md").write_text(metrics_table({f"{e.policy} on {e.split}": summary}))
    log.info("eval %s on %s: %s", e.policy, e.split, json.dumps({k: round(v, 4) for k, v in summary.items()}))
    if e.report:
        log.info("report: %s", write_report([run_dir], panoramas=e.report_panoramas))
    return summary


def run(cfg: DictConfig) -> dict[str, Any]:
    ctx = start_run(cfg)
    summary = evaluate_checkpoint(cfg, ctx.run_dir, resume=ctx.resume)
    print(metrics_table({f"{cfg.eval.policy} on {cfg.eval.split}": summary}))
    return summary
