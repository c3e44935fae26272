"""Experiment trackers beside the canonical ``metrics.jsonl``: ``logger=[csv, tensorboard, wandb, mlflow]``.

Every row the stages log goes to ``metrics.jsonl`` / ``metrics.csv`` first (what ``tabulate`` and ``compare``
read), then, as scalars at step ``iteration``, to each chosen TorchRL logger (``torchrl.record.loggers``). Files
go under ``<run>/trackers/``: TensorBoard event files, TorchRL's CSV files, the W&B run folder (online, or offline
with ``WANDB_MODE=offline`` / ``trackers.wandb_mode=offline``) and an MLflow file store (``trackers.mlflow_uri``
points elsewhere, e.g. a tracking server).

One set of trackers is open per process: opening the next stage's (``stage=pipeline``) closes the previous one.
"""

from __future__ import annotations

import atexit
import logging
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["TRACKERS", "Trackers", "open_trackers", "close_all"]

log = logging.getLogger(__name__)

TRACKERS = ("csv", "tensorboard", "wandb", "mlflow")
_PACKAGES = {"tensorboard": "tensorboard", "wandb": "wandb", "mlflow": "mlflow-skinny"}
_OPEN: list[Trackers] = []


def _check_names(names: Sequence[str]) -> list[str]:
    if isinstance(names, str):
        names = [n for n in names.strip("[]").split(",") if n.strip()]
    names = [str(n).strip() for n in names]
    bad = [n for n in names if n not in TRACKERS]
    if bad:
        raise ValueError(f"logger={names}: unknown tracker(s) {bad}; allowed: any subset of {list(TRACKERS)}")
    return list(dict.fromkeys(names))


class Trackers:
    """The chosen TorchRL loggers of one run; ``log(row)`` sends a metrics row's finite numbers to each."""

    def __init__(self, names: Sequence[str], run_dir: str | Path, *, exp_name: str, project: str = "etp-rl",
                 mlflow_uri: str | None = None, wandb_mode: str | None = None,
                 config: Mapping[str, Any] | None = None) -> None:
        from torchrl.record.loggers import get_logger  # noqa: PLC0415

        self.names = _check_names(names)
        self.dir = Path(run_dir) / "trackers"
        self.loggers: dict[str, Any] = {}
        for name in self.names:
            kwargs: dict[str, Any] = {}
            if name == "wandb":
                kwargs["wandb_kwargs"] = {"project": project, "reinit": "finish_previous",
                                          **({"mode": wandb_mode} if wandb_mode else {})}
            try:
                if name == "mlflow" and mlflow_uri:
                    from torchrl.record.loggers.mlflow import MLFlowLogger  # noqa: PLC0415

                    logger = MLFlowLogger(exp_name=project, tracking_uri=mlflow_uri, tags={"run": exp_name})
                elif name == "mlflow":  # a local file store (MLflow >= 3 wants an explicit opt-in for it)
                    os.environ.setdefault("MLFLOW_ALLOW_FILE_STORE", "true")
                    logger = get_logger("mlflow", str(self.dir / "mlruns"), project,
                                        mlflow_kwargs={"tags": {"run": exp_name}})
                else:
                    logger = get_logger(name, str(self.dir), exp_name, **kwargs)
            except ImportError as err:
                raise ImportError(f"logger={self.names} needs the {_PACKAGES.get(name, name)!r} package "
                                  f"(pip install 'etp-rl[trackers]'): {err}") from err
            if config is not None:
                logger.log_hparams(_flat(config))
            self.loggers[name] = logger
        log.info("trackers %s under %s", self.names, self.dir)

    def log(self, row: Mapping[str, Any]) -> None:
        step = row.get("iteration")
        for key, v in row.items():
            if key == "iteration" or isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                continue
            for logger in self.loggers.values():
                logger.log_scalar(key, float(v), step=step)
        tb = self.loggers.get("tensorboard")
        if tb is not None:
            tb.experiment.flush()  # readable while the run goes on

    def close(self) -> None:
        for name, logger in self.loggers.items():
            try:
                if name == "tensorboard":
                    logger.experiment.close()
                elif name == "wandb":
                    logger.experiment.finish()
                elif name == "mlflow":
                    import mlflow  # noqa: PLC0415

                    mlflow.end_run()
            except Exception as err:  # closing must not hide the run's own result
                log.warning("closing tracker %s failed: %s", name, err)
        self.loggers = {}
        if self in _OPEN:
            _OPEN.remove(self)


def _flat(cfg: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested config -> ``{"a.b": scalar}`` (TensorBoard's hparams take scalars only)."""
    out: dict[str, Any] = {}
    for k, v in cfg.items():
        if isinstance(v, Mapping):
            out |= _flat(v, f"{prefix}{k}.")
        else:
            out[f"{prefix}{k}"] = v if isinstance(v, int | float | str | bool) else str(v)
    return out


def open_trackers(names: Sequence[str] | None, run_dir: str | Path, *, exp_name: str,
                  settings: Mapping[str, Any] | None = None, config: Mapping[str, Any] | None = None
                  ) -> Trackers | None:
    """Close the trackers still open in this process, then open ``names`` (None / empty: none)."""
    close_all()
    names = _check_names(names or [])
    if not names:
        return None
    s = dict(settings or {})
    t = Trackers(names, run_dir, exp_name=exp_name, project=s.get("project") or "etp-rl",
                 mlflow_uri=s.get("mlflow_uri"), wandb_mode=s.get("wandb_mode"), config=config)
    _OPEN.append(t)
    return t


def close_all() -> None:
    for t in list(_OPEN):
        t.close()


atexit.register(close_all)
