"""Evaluation settings (docs/reference.md §9)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["EvalConfig"]


@dataclass
class EvalConfig:
    split: str = "val_unseen"
    num_episodes: int = -1
    """-1: every episode of the split exactly once."""
    num_envs: int = 16
    num_pictures: int = 4
    """Top-down pictures of the first episodes."""
    shuffle_instructions: bool = False
    """Give each episode another episode's instruction (the 'does it read?' control)."""
    policy: str = "planner"
    """planner | expert | stop | random | forward (trivial baselines)."""
    trace: bool = True
    """Write trace.jsonl: per-step positions, distances, candidates and action probabilities (~6 KB per episode)."""
    report: bool = True
    """Write report.html (python -m etp_rl.report) at the end; needs trace for paths and failure kinds."""
    report_panoramas: int = 24
    """Episodes of the report that get panorama strips (house world; rendered at the recorded poses)."""
