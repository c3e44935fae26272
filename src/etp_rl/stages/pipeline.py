"""``stage=pipeline`` (the default job): pretrain -> DAgger SFT -> GRPO RFT, each from the previous checkpoint,
then every stage's best checkpoint evaluated on ``eval.split``, into one table (``results.md``).

Each stage runs in its own sub-folder (``pretrain/``, ``sft/``, ``rft/``, ``eval_<stage>/``) with exactly the
outputs it has when run alone, so any stage can be re-run by hand from there.
"""

from __future__ import annotations

import json
import logging
from typing import Any

from omegaconf import DictConfig, OmegaConf, open_dict

from etp_rl.stages.common import start_run

__all__ = ["run"]

log = logging.getLogger(__name__)


def _sub(cfg: DictConfig, stage: str, run_dir, **extra: Any) -> DictConfig:
    c = cfg.copy()
    with open_dict(c):
        c.stage = {"name": stage}
        c.run_dir = str(run_dir)
        started = (run_dir / "checkpoints").exists() or (run_dir / "episodes.jsonl").exists()  # training / eval
        c.resume = bool(cfg.get("resume", False)) and started
        for k, v in extra.items():
            OmegaConf.update(c, k, v, merge=True)
    return c


def run(cfg: DictConfig) -> dict[str, Any]:
    from etp_rl.stages import evaluate, pretrain, rft, sft  # noqa: PLC0415

    ctx = start_run(cfg)
    d = ctx.run_dir
    steps = list(cfg.pipeline.stages)
    init = cfg.get("init_from")
    done: dict[str, str] = {}
    for name, module in (("pretrain", pretrain), ("sft", sft), ("rft", rft)):
        if name not in steps:
            continue
        log.info("pipeline: %s (init_from=%s)", name, init)
        module.run(_sub(cfg, name, d / name, init_from=init))
        init = str(d / name)
        done[name] = init
    table: dict[str, dict[str, float]] = {}
    for name, ckpt in done.items():
        c = _sub(cfg, "eval", d / f"eval_{name}", init_from=ckpt, **{"eval.num_episodes": cfg.pipeline.eval_episodes})
        (d / f"eval_{name}").mkdir(parents=True, exist_ok=True)
        table[name] = evaluate.evaluate_checkpoint(c, d / f"eval_{name}", resume=c.resume)
    md = evaluate.metrics_table({f"{k} ({cfg.eval.split})": v for k, v in table.items()})
    (d / "results.md").write_text(md)
    (d / "results.json").write_text(json.dumps(table, indent=2))
    print(md)
    return table
