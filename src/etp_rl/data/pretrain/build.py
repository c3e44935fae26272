"""Build a sharded pretraining set from a typed config (YAML file and/or ``key=value`` overrides).

    python -m etp_rl.data.pretrain.build --out runs/pretrain_set --config mix.yaml total=100000 seed=1

``mix.yaml`` follows :class:`PretrainSetConfig` (validated by OmegaConf's structured schema: an unknown key or a
wrong type is an error naming the key)::

    total: 20000
    sources:
      - {name: r2r, path: envs/house_default/r2r/train/train.json.gz, task_id: 1, ratio: 2}
      - {name: gemini, path: runs/annotate/episodes.json.gz, task_id: 3, ratio: 1}
      - {name: rxr, path: envs/house_default/rxr/train/train_guide.json.gz, task_id: 2, ratio: 1}
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any, Sequence

import yaml
from omegaconf import OmegaConf

from .mixture import build_pretrain_set
from .sources import PretrainSetConfig, SourceConfig, sources_from_config

__all__ = ["load_set_config", "build_from_config", "main"]

log = logging.getLogger(__name__)


def load_set_config(path: str | Path | None = None, overrides: Sequence[str] = ()) -> PretrainSetConfig:
    """The :class:`PretrainSetConfig` of a YAML file (optional) with dot-list ``overrides`` applied on top."""
    cfg = OmegaConf.structured(PretrainSetConfig)
    if path is not None:
        cfg = OmegaConf.merge(cfg, OmegaConf.load(path))
    for o in overrides:  # one by one, so that list items can be addressed: sources.1.ratio=2
        key, eq, value = o.partition("=")
        if not eq:
            raise ValueError(f"override {o!r} is not key=value")
        OmegaConf.update(cfg, key, yaml.safe_load(value), merge=True)
    d: dict[str, Any] = OmegaConf.to_container(cfg, resolve=True)  # type: ignore[assignment]
    d["sources"] = [SourceConfig(**s) for s in d["sources"]]
    return PretrainSetConfig(**d)


def build_from_config(cfg: PretrainSetConfig, out_dir: str | Path, **kw: Any) -> dict:
    """Build the set ``cfg`` describes into ``out_dir``; ``kw`` goes to the sources (e.g. ``tokenize=``)."""
    return build_pretrain_set(sources_from_config(cfg, **kw), out_dir, total=cfg.total, shard_size=cfg.shard_size,
                              seed=cfg.seed)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="output folder (must be empty or absent)")
    ap.add_argument("--config", default=None, help="YAML file of a PretrainSetConfig")
    ap.add_argument("overrides", nargs="*", help="key=value overrides, e.g. total=1000 sources.0.ratio=2")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    manifest = build_from_config(load_set_config(args.config, args.overrides), args.out)
    log.info("sources: %s", [(s["name"], s["task_id"], s["count"]) for s in manifest["sources"]])
    return manifest


if __name__ == "__main__":
    main()
