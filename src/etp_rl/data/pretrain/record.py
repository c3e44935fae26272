"""One pretraining sample: an instruction (text + BERT ids), its task id, and the trajectory it describes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PretrainRecord", "TASK_R2R", "TASK_RXR", "TASK_AUGMENTED"]

TASK_R2R, TASK_RXR, TASK_AUGMENTED = 1, 2, 3  # docs/architecture.md §4.7 ("instruction","task_id")


@dataclass(frozen=True)
class PretrainRecord:
    """A trajectory-instruction pair of the joint pretraining set (docs/architecture.md §6, stage 1).

    Attributes:
        traj_id: trajectory id (string form; several records may share it, e.g. six annotations).
        scene_id: the scene/house the path is in.
        task_id: 1 R2R-style, 2 RxR-style, 3 augmented / LLM-annotated.
        source: name of the source it came from (e.g. ``"r2r"``, ``"prevalent"``, ``"gemini"``).
        instruction: the text.
        tokens: ``[L]`` int32 bert-base-uncased ids with [CLS]/[SEP].
        path: ``[n, 3]`` float32 viewpoint positions (Habitat coordinates).
        start_yaw: start heading (radians).
        nodes: ``[n]`` int32 graph node ids of the viewpoints where the world has a graph, else None.
    """

    traj_id: str
    scene_id: str
    task_id: int
    source: str
    instruction: str
    tokens: np.ndarray
    path: np.ndarray
    start_yaw: float = 0.0
    nodes: np.ndarray | None = None
