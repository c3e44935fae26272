"""data layer (see docs/architecture.md §2): typed episode records and the readers/writers of the benchmark files."""

from __future__ import annotations

from etp_rl.data.episode import Goal, GTTrajectory, Instruction, Quat, Vec3, VLNEpisode
from etp_rl.data.errors import EpisodeFormatError, UnknownSplitError
from etp_rl.data.r2r_discrete import R2R_SPLITS, R2RPath, load_r2r, load_r2r_split, save_r2r
from etp_rl.data.vlnce_files import (
    GOALLESS_SPLITS,
    KNOWN_SPLITS,
    R2R_CE_DIRNAME,
    TASK_ID_INFO_KEY,
    EpisodeFile,
    episode_from_json,
    episode_to_json,
    load_episodes,
    load_gt,
    load_split,
    save_episodes,
    save_gt,
)

__all__ = [
    # records (episode.py)
    "Vec3",
    "Quat",
    "Instruction",
    "Goal",
    "VLNEpisode",
    "GTTrajectory",
    # errors
    "EpisodeFormatError",
    "UnknownSplitError",
    # R2R-CE / RxR-CE files
    "EpisodeFile",
    "GOALLESS_SPLITS",
    "KNOWN_SPLITS",
    "R2R_CE_DIRNAME",
    "TASK_ID_INFO_KEY",
    "load_episodes",
    "save_episodes",
    "load_gt",
    "save_gt",
    "load_split",
    "episode_from_json",
    "episode_to_json",
    # discrete R2R
    "R2RPath",
    "R2R_SPLITS",
    "load_r2r",
    "save_r2r",
    "load_r2r_split",
]
