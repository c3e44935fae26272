"""Trajectory segmentation annotation (paper §III-A): three split schemes into 1, 2 and 3 sub-tasks.

A trajectory of ``n`` viewpoints has ``n - 1`` moves. A scheme with ``k`` sub-tasks cuts the moves into ``k``
contiguous, non-empty runs at ``k - 1`` distinct random viewpoints; sub-task ``s`` covers viewpoints
``start..end`` (inclusive, consecutive sub-tasks share their boundary viewpoint). The model writes two
descriptions per sub-task; concatenating description ``j`` of every sub-task of a scheme gives one full
instruction, so the three schemes give 2 + 2 + 2 = 6 instructions per trajectory from one request.

A trajectory with fewer moves than sub-tasks asked (e.g. 2 moves, 3 sub-tasks) gets as many sub-tasks as
it has moves: its scheme is still listed, so every trajectory still yields six instructions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SubTask", "SplitScheme", "split_schemes", "DESCRIPTIONS_PER_SUBTASK", "SCHEME_SIZES"]

SCHEME_SIZES = (1, 2, 3)  # sub-tasks per scheme (paper: "randomly splitting the trajectory into 1/2/3")
DESCRIPTIONS_PER_SUBTASK = 2


@dataclass(frozen=True)
class SubTask:
    """Viewpoints ``start..end`` (inclusive) of one sub-task."""

    start: int
    end: int

    def __post_init__(self) -> None:
        if self.end <= self.start:
            raise ValueError(f"sub-task must cover at least one move, got {self.start}..{self.end}")


@dataclass(frozen=True)
class SplitScheme:
    """One way of cutting the trajectory into contiguous sub-tasks."""

    subtasks: tuple[SubTask, ...]

    @property
    def cuts(self) -> tuple[int, ...]:
        """Interior boundary viewpoints."""
        return tuple(s.end for s in self.subtasks[:-1])


def split_schemes(
    n_viewpoints: int, rng: np.random.Generator, sizes: tuple[int, ...] = SCHEME_SIZES
) -> tuple[SplitScheme, ...]:
    """Random split schemes of a trajectory of ``n_viewpoints`` (>= 2).

    Args:
        n_viewpoints: viewpoints on the trajectory.
        rng: numpy generator (seed it per trajectory for reproducible prompts and caching).
        sizes: sub-tasks per scheme.

    Returns:
        One :class:`SplitScheme` per entry of ``sizes``.

    Examples:
        >>> s = split_schemes(6, np.random.default_rng(0))
        >>> [len(x.subtasks) for x in s], s[0].subtasks[0]
        ([1, 2, 3], SubTask(start=0, end=5))
    """
    if n_viewpoints < 2:
        raise ValueError(f"a trajectory needs at least 2 viewpoints to segment, got {n_viewpoints}")
    moves = n_viewpoints - 1
    out = []
    for k in sizes:
        k_eff = max(1, min(int(k), moves))
        cuts = np.sort(rng.choice(np.arange(1, moves), size=k_eff - 1, replace=False)) if k_eff > 1 else []
        bounds = [0, *[int(c) for c in cuts], moves]
        out.append(SplitScheme(tuple(SubTask(bounds[i], bounds[i + 1]) for i in range(k_eff))))
    return tuple(out)
