"""Which episodes of a split an env plays: the paper's 90/10 train subsets, a filter and a cap, for every world."""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Sequence
from typing import Any

from etp_rl.data.episode import VLNEpisode

__all__ = ["EpisodeFilter", "select_episodes", "subset_of"]

EpisodeFilter = Callable[[VLNEpisode], bool]
SUBSETS = ("all", "sft", "rft")


def subset_of(trajectory_id: Any, subset: str, *, num_buckets: int = 10, rft_buckets: int = 1) -> bool:
    """The paper's 90/10 split of the training episodes, by trajectory (all instructions of a path together).

    ``subset``: ``"all"``, ``"sft"`` (buckets ``rft_buckets..9``: 90 %) or ``"rft"`` (the other 10 %). The bucket
    is ``sha1(str(trajectory_id)) mod num_buckets``: stable across runs, machines and Python versions.
    """
    if subset == "all":
        return True
    if subset not in SUBSETS:
        raise ValueError(f"train_subset must be 'all', 'sft' or 'rft', got {subset!r}")
    bucket = int(hashlib.sha1(str(trajectory_id).encode()).hexdigest(), 16) % num_buckets
    return (bucket < rft_buckets) == (subset == "rft")


def select_episodes(
    episodes: Sequence[VLNEpisode],
    *,
    subset: str = "all",
    episode_filter: EpisodeFilter | None = None,
    max_episodes: int = -1,
    what: str = "the split",
) -> list[int]:
    """Indices (in split order) of the episodes to play: those of ``subset`` that pass ``episode_filter``, the first
    ``max_episodes`` of them (``<= 0``: all).

    Raises:
        ValueError: an unknown ``subset``, or nothing left (naming ``what`` and the selection).
    """
    if subset not in SUBSETS:
        raise ValueError(f"train_subset must be 'all', 'sft' or 'rft', got {subset!r}")
    keep = [i for i, e in enumerate(episodes)
            if subset_of(e.trajectory_id, subset) and (episode_filter is None or episode_filter(e))]
    if max_episodes > 0:
        keep = keep[:max_episodes]
    if not keep:
        raise ValueError(f"no episodes left in {what} ({len(episodes)} episodes) after subset={subset!r}"
                         + (", episode_filter" if episode_filter is not None else ""))
    return keep
