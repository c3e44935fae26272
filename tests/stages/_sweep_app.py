"""The training entry point on the box world, for launcher tests (tests/stages/test_sweeps.py).

The world is registered inside the task function, so every process a launcher starts (joblib's loky workers,
submitit's jobs) registers it too; PYTHONPATH must hold tests/stages and tests/envs.
"""

from __future__ import annotations

import logging

import hydra
from omegaconf import DictConfig

import etp_rl.conf  # noqa: F401  (its launcher-config warning filter)
import etp_rl.config  # noqa: F401  (the typed schemas)

log = logging.getLogger(__name__)


@hydra.main(version_base=None, config_path="pkg://etp_rl.conf", config_name="config")
def main(cfg: DictConfig) -> None:
    import _box_world  # noqa: F401,PLC0415  (registers env.name=box in this process)

    from etp_rl.train import run_stage  # noqa: PLC0415

    run_stage(cfg)
    log.info("stage %s finished", cfg.stage.name)


if __name__ == "__main__":
    main()
