"""Where things live: the repository, the real data root and the world assets."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["repo_root", "data_root", "envs_root"]

DATA_ROOT_ENV = "ETP_RL_DATA_ROOT"


def repo_root() -> Path:
    """The checkout root (three levels above this file in a `src/` layout)."""
    return Path(__file__).resolve().parents[2]


def data_root() -> Path:
    """The real-data root: ``$ETP_RL_DATA_ROOT`` if set, else ``<repo>/../shared/data``.

    It may not exist; callers that need it raise (or tests skip) with a message saying what to get.
    """
    env = os.environ.get(DATA_ROOT_ENV)
    if env:
        return Path(env).expanduser().resolve()
    return (repo_root().parent / "shared" / "data").resolve()


def envs_root() -> Path:
    """Folder of world/dataset assets (manifests and small generated episode files): ``<repo>/envs``."""
    env = os.environ.get("ETP_RL_ENVS_ROOT")
    return Path(env).expanduser().resolve() if env else repo_root() / "envs"
