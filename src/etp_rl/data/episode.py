"""Typed episode records shared by every world (R2R-CE / RxR-CE schema, docs/conventions.md §1).

One definition serves the real R2R-CE files, the MP3D-graph world and the house world, so the house
world's generated episodes are written in the same format and read by the same readers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["GTTrajectory", "Goal", "Instruction", "Quat", "VLNEpisode", "Vec3"]

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]  # [x, y, z, w], yaw-only about +y


@dataclass(frozen=True)
class Instruction:
    """``episode["instruction"]``. ``instruction_tokens`` index the file's ``instruction_vocab`` (0 = pad)."""

    instruction_text: str
    instruction_tokens: tuple[int, ...] | None = None
    # RxR-CE extras (None for R2R-CE)
    instruction_id: str | None = None
    language: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)  # any other key, kept for exact round trips


@dataclass(frozen=True)
class Goal:
    position: Vec3
    radius: float | None = 3.0


@dataclass(frozen=True)
class VLNEpisode:
    """One VLN-CE episode. ``episode_id``/``trajectory_id`` keep the file's type (int for R2R-CE, str for RxR-CE).

    ``task_id`` is ours (not in the file format): 1 R2R-style, 2 RxR-style, 3 augmented/LLM-annotated.
    The writers store a ``task_id`` other than 1 as ``info["task_id"]`` (``data/vlnce_files.py``).
    ``extra`` keeps any other top-level key of the file's episode (e.g. RxR's ``split``) for exact round trips.
    """

    episode_id: int | str
    trajectory_id: int | str
    scene_id: str
    start_position: Vec3
    start_rotation: Quat
    instruction: Instruction
    goals: tuple[Goal, ...] | None = None
    reference_path: tuple[Vec3, ...] | None = None
    info: dict[str, Any] | None = None
    task_id: int = 1
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def scan(self) -> str:
        """The scene name: ``mp3d/<scan>/<scan>.glb`` -> ``<scan>``; house world ids are returned as is."""
        s = self.scene_id
        if s.endswith(".glb"):
            return s.rsplit("/", 1)[-1][: -len(".glb")]
        return s


@dataclass(frozen=True)
class GTTrajectory:
    """One ``*_gt.json.gz`` entry: shortest-path-follower actions and locations (docs/conventions.md §1.3)."""

    actions: tuple[int, ...]
    forward_steps: int
    locations: tuple[Vec3, ...]
