"""The paper's training-free annotation pipeline (§III-A): composites, segmentation, prompt, model clients.

Entry points: :func:`annotate_trajectories` (world-agnostic; views via ``render_fn``), :class:`LocalAnnotator`
(offline default), :class:`GeminiClient` (``pip install etp-rl[gemini]``), :class:`CachedClient`,
:func:`make_client`. The house-world CLI is ``python -m etp_rl.stages.annotate``.
"""

from __future__ import annotations

from pathlib import Path

from .cache import CachedClient, ResponseCache
from .composite import PANORAMA_LEFT_FRONT_RIGHT, arrow_columns, make_composites, save_png, select_lfr_views
from .gemini import GeminiClient, RateLimiter
from .geometry import TrajectoryHeadings, trajectory_headings, wrap_angle, yaw_towards
from .local import LocalAnnotator
from .pipeline import (
    AUGMENTED_TASK_ID,
    AnnotateConfig,
    AnnotatedTrajectory,
    RenderFn,
    TrajectoryInput,
    annotate_trajectories,
    prepare_request,
    to_episodes,
)
from .prompt import AnnotationParseError, assemble_instructions, build_prompt, parse_answer, prepend_turn_around
from .records import AnnotationRequest, AnnotationResponse, AnnotatorClient, Landmark, ViewpointTruth
from .segmentation import SplitScheme, SubTask, split_schemes
from .stats import AnnotationStats, TextStats, text_stats

__all__ = [
    "AUGMENTED_TASK_ID",
    "AnnotateConfig",
    "AnnotatedTrajectory",
    "AnnotationParseError",
    "AnnotationRequest",
    "AnnotationResponse",
    "AnnotationStats",
    "AnnotatorClient",
    "CachedClient",
    "GeminiClient",
    "Landmark",
    "LocalAnnotator",
    "PANORAMA_LEFT_FRONT_RIGHT",
    "RateLimiter",
    "RenderFn",
    "ResponseCache",
    "SplitScheme",
    "SubTask",
    "TextStats",
    "TrajectoryHeadings",
    "TrajectoryInput",
    "ViewpointTruth",
    "annotate_trajectories",
    "arrow_columns",
    "assemble_instructions",
    "build_prompt",
    "make_client",
    "make_composites",
    "parse_answer",
    "prepare_request",
    "prepend_turn_around",
    "save_png",
    "select_lfr_views",
    "split_schemes",
    "text_stats",
    "to_episodes",
    "trajectory_headings",
    "wrap_angle",
    "yaw_towards",
]


def make_client(kind: str = "local", *, cache_path: str | Path | None = None, **kwargs) -> CachedClient:
    """``kind`` = "local" (default, offline) or "gemini"; wrapped in an on-disk cache when ``cache_path``."""
    if kind == "local":
        inner = LocalAnnotator(**kwargs)
    elif kind == "gemini":
        inner = GeminiClient(**kwargs)
    else:
        raise ValueError(f"annotator kind must be 'local' or 'gemini', got {kind!r}")
    return CachedClient(inner, ResponseCache(cache_path if cache_path is not None else ":memory:"))
