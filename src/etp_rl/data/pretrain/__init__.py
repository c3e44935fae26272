"""Multi-source pretraining sets (docs/architecture.md §6 stage 1): mixing by ratio with task ids, sharded memory-mapped files."""

from __future__ import annotations

from .dataset import PretrainSet
from .mixture import FORMAT_VERSION, SourceSpec, build_pretrain_set, mixture_counts
from .record import TASK_AUGMENTED, TASK_R2R, TASK_RXR, PretrainRecord
from .sources import PretrainSetConfig, SourceConfig, episode_records, episodes_source, sources_from_config

__all__ = [
    "FORMAT_VERSION",
    "PretrainRecord",
    "PretrainSet",
    "PretrainSetConfig",
    "SourceConfig",
    "SourceSpec",
    "TASK_AUGMENTED",
    "TASK_R2R",
    "TASK_RXR",
    "build_pretrain_set",
    "episode_records",
    "episodes_source",
    "mixture_counts",
    "sources_from_config",
]
