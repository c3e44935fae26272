"""What a world is to ``make_env``: how it reads a split, and the simulator and parts it plays a selection on.

A world registers one :class:`WorldSpec` in ``envs.factory.WORLDS``:

* ``load(cfg, split)`` reads the split once and returns an object with ``.episodes``: every episode record
  (:class:`~etp_rl.data.episode.VLNEpisode`, split order), which :func:`~etp_rl.envs.selection.select_episodes`
  picks from. The house world returns the :class:`~etp_rl.data.vlnce_files.EpisodeFile` (records + GT); the
  MP3D-graph world the whole split already tensorised (an :class:`~etp_rl.envs.episode_tensors.EpisodeSet`).
* ``build(cfg, split, index, tokenizer)`` returns the :class:`WorldParts` that plays ``split.episodes[index]``.

Every world goes through the same selection and the same ``TopoNavEnv`` construction; only these two differ.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from etp_rl.envs.config import EnvConfig
from etp_rl.envs.episode_tensors import EpisodeSet, Tokenizer
from etp_rl.nav.controller import LowLevelController, PathRecorder
from etp_rl.sim.base import Simulator

__all__ = ["WorldParts", "WorldSpec"]


@dataclass
class WorldParts:
    """The parts of one env: the simulator (``batch_size`` = ``env.num_envs``), the episodes it plays, and the
    world's own featuriser / waypoint predictor / controller (``None``: the ones the ``env`` config names)."""

    sim: Simulator
    episodes: EpisodeSet
    featurizer: Any = None
    waypoint_predictor: Any = None
    controller_factory: Callable[[Simulator, PathRecorder], LowLevelController] | None = None


@dataclass(frozen=True)
class WorldSpec:
    """One entry of ``WORLDS`` (see the module docstring)."""

    load: Callable[[EnvConfig, str], Any]
    """``(cfg, split) -> split object`` with ``.episodes`` (the records selection runs on)."""
    build: Callable[[EnvConfig, Any, Sequence[int], Tokenizer | None], WorldParts]
    """``(cfg, split object, selected indices, tokenizer or None) -> WorldParts``."""
