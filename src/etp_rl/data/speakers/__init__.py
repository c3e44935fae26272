"""Instruction speakers for generated episodes (docs/architecture.md §7): concise R2R-like, R2R clauses, RxR-like, hallucinating."""

from __future__ import annotations

from .clause_speaker import ClauseSpeaker
from .concise import ConciseSpeaker
from .description import LandmarkMention, PathDescription, PathSegment, turn_class
from .hallucinating import HallucinatingSpeaker, HallucinationConfig, Hallucinations
from .rxr_like import RxRLikeSpeaker

__all__ = [
    "ClauseSpeaker",
    "ConciseSpeaker",
    "HallucinatingSpeaker",
    "HallucinationConfig",
    "Hallucinations",
    "LandmarkMention",
    "PathDescription",
    "PathSegment",
    "RxRLikeSpeaker",
    "turn_class",
]
