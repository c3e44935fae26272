"""Hydra entry point: ``python -m etp_rl.train stage=pretrain|sft|rft|eval [overrides]``.

This file only dispatches ``stage=`` to ``etp_rl.stages.<name>.run(cfg)``. Each stage is one
readable function in its own module.
"""

from __future__ import annotations

import importlib
import logging
import sys

import hydra
from omegaconf import DictConfig

import etp_rl.conf  # noqa: F401  (its launcher-config warning filter)
import etp_rl.config  # noqa: F401  (registers the typed schemas with Hydra's ConfigStore)
from etp_rl.config.validation import ConfigError
from etp_rl.runtime import CheckpointError, RunFolderLocked, release_run_locks

log = logging.getLogger(__name__)

__all__ = ["main", "run_stage"]


STAGE_MODULES = {"pretrain": "pretrain", "sft": "sft", "rft": "rft", "eval": "evaluate", "pipeline": "pipeline"}


class StageNotBuiltError(RuntimeError):
    """Raised for a stage whose implementation does not exist yet (never a stub that pretends to train)."""


def run_stage(cfg: DictConfig) -> object:
    """Import ``etp_rl.stages.<cfg.stage.name>`` and call its ``run(cfg)``; the run folders it locked are
    released when it returns or fails."""
    name = cfg.stage.name
    module_name = f"etp_rl.stages.{STAGE_MODULES.get(name, name)}"
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        if err.name != module_name:
            raise
        raise StageNotBuiltError(
            f"stage={name!r} is not implemented yet in this version of etp-rl "
            f"(no module {module_name}); nothing was trained."
        ) from None
    try:
        return module.run(cfg)
    finally:
        release_run_locks()


@hydra.main(version_base=None, config_path="conf", config_name="config")
def main(cfg: DictConfig) -> None:
    try:
        run_stage(cfg)
        log.info("stage %s finished", cfg.stage.name)  # with the start line, the job's span in its log
    except (StageNotBuiltError, ConfigError, RunFolderLocked, CheckpointError) as err:
        log.error("%s", err)
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
