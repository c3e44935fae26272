"""Typed Hydra schemas, one per config group; the YAML files in ``conf/`` select and override."""

from __future__ import annotations

from hydra.core.config_store import ConfigStore

from .evaluate import EvalConfig
from .optim import OptimConfig
from .pretrain import PretrainConfig, PretrainSource
from .rft import AdvantageConfig, GRPOLossConfig, RFTConfig
from .run import RunConfig
from .sft import SFTConfig

__all__ = [
    "AdvantageConfig", "EvalConfig", "GRPOLossConfig", "OptimConfig", "PretrainConfig", "PretrainSource",
    "RFTConfig", "RunConfig", "SFTConfig", "register_configs",
]


def register_configs() -> None:
    """Register the schemas as ``base_<group>`` in Hydra's ConfigStore (idempotent)."""
    cs = ConfigStore.instance()
    cs.store(group="pretrain", name="base_pretrain", node=PretrainConfig)
    cs.store(group="sft", name="base_sft", node=SFTConfig)
    cs.store(group="rft", name="base_rft", node=RFTConfig)
    cs.store(group="eval", name="base_eval", node=EvalConfig)


register_configs()
