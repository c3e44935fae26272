"""``TopoNavEnv`` on the real Matterport3D graphs with real R2R instructions (docs/architecture.md §3.2).

Pieces: ``MP3DGraphSim`` (agents on viewpoints), ``GraphViewFeaturizer`` (blind geometric features, or an HDF5
feature file), ``GraphOracleWaypoints`` (true neighbours as candidates) and ``GraphController`` (moves walk
edges; recorded every 0.25 m). ``graph_episode_set`` turns :class:`GraphEpisode` records into the env's
``EpisodeSet``: start / goal = viewpoint floor points, SPL's shortest length = the graph geodesic, and the nDTW
reference = the R2R-CE ``*_gt.json.gz`` locations where given (val splits), else the graph path sampled every
0.25 m.

    >>> env = make_r2r_graph_env("val_unseen", batch_size=8)  # doctest: +SKIP
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import numpy as np
import torch

from etp_rl.data.episode import Goal, GTTrajectory, Instruction, VLNEpisode
from etp_rl.data.mp3d_connectivity import ScanGraph, load_scan_graph, scene_split
from etp_rl.data.r2r_graph import (
    GraphEpisode,
    MappingReport,
    load_r2r_ce_split,
    r2r_ce_graph_episodes,
    r2r_graph_episodes,
)
from etp_rl.envs.config import EnvConfig
from etp_rl.envs.contract import ObsDims
from etp_rl.envs.episode_tensors import EpisodeSet, default_tokenizer
from etp_rl.envs.topo_nav import TopoNavEnv
from etp_rl.envs.world import WorldParts
from etp_rl.nav.graph_controller import GraphController
from etp_rl.nav.graph_oracle import GraphOracleWaypoints
from etp_rl.perception.graph_features import GraphViewFeaturizer
from etp_rl.sim.mp3d import MP3DGraphSim

__all__ = ["densify", "graph_episode_set", "graph_world", "graph_world_parts", "load_graph_split",
           "load_graph_world_split", "make_r2r_graph_env"]

logger = logging.getLogger(__name__)


def densify(points: np.ndarray, step_m: float = 0.25) -> np.ndarray:
    """Points [P,3] resampled along the polyline every ``step_m`` (vertices kept) -> [Q,3]."""
    out = [points[:1]]
    for a, b in itertools.pairwise(points):
        n = max(int(np.ceil(np.linalg.norm(b - a) / step_m)), 1)
        t = np.arange(1, n + 1, dtype=np.float64)[:, None] / n
        out.append(a + t * (b - a))
    return np.concatenate(out)


def _vln_episode(e: GraphEpisode, g: ScanGraph, step_m: float) -> VLNEpisode:
    nodes = [g.node(v) for v in e.path]
    pts = g.floor_pos[nodes]
    yaw = float(e.start_yaw)
    return VLNEpisode(
        episode_id=e.episode_id, trajectory_id=e.trajectory_id, scene_id=f"mp3d/{e.scan}/{e.scan}.glb",
        start_position=tuple(map(float, pts[0])), start_rotation=(0.0, float(np.sin(yaw / 2)), 0.0, float(np.cos(yaw / 2))),
        instruction=Instruction(instruction_text=e.instruction_text),
        goals=(Goal(position=tuple(map(float, pts[-1])), radius=3.0),),
        reference_path=tuple(tuple(map(float, p)) for p in densify(pts, step_m)),
        info={"geodesic_distance": float(g.dist[nodes[0], nodes[-1]]), "ce_geodesic_distance": e.ce_geodesic},
        task_id=e.task_id,
    )


def graph_episode_set(
    episodes: list[GraphEpisode],
    *,
    max_text_len: int = 80,
    gt: dict[str, GTTrajectory] | None = None,
    step_m: float = 0.25,
    root: str | Path | None = None,
) -> EpisodeSet:
    """``EpisodeSet`` of graph episodes (see the module docstring); ``gt`` keyed by ``str(episode_id)``."""
    if not episodes:
        raise ValueError("graph_episode_set: no episodes")
    vln = [_vln_episode(e, load_scan_graph(e.scan, root), step_m) for e in episodes]
    es = EpisodeSet.build(vln, max_text_len=max_text_len, gt=gt, tokenizer=default_tokenizer())
    # exact graph values (EpisodeSet.build recomputes the start yaw from the quaternion: keep ours exactly)
    es.start_yaw = torch.tensor([e.start_yaw for e in episodes], dtype=torch.float32)
    return es


def load_graph_split(
    split: str,
    *,
    source: Literal["r2r_ce", "r2r"] = "r2r_ce",
    root: str | Path | None = None,
    max_text_len: int = 80,
    use_gt: bool = True,
    limit: int | None = None,
    on_error: Literal["raise", "skip"] = "raise",
) -> tuple[EpisodeSet, MappingReport]:
    """Read a split as an ``EpisodeSet`` for the graph env, with its read/mapping report.

    ``source="r2r_ce"`` keeps the R2R-CE episode ids (so the val ``*_gt.json.gz`` locations are the nDTW
    reference when ``use_gt``); ``"r2r"`` uses the discrete R2R file (one episode per instruction). Both are read
    by the validated readers (``load_split`` checks that the GT keys are the episode ids).
    ``limit`` keeps the first episodes only (smoke tests).
    """
    graphs = {s: load_scan_graph(s, root) for s in scene_split(split, root)}
    gt = None
    if source == "r2r_ce":
        ef = load_r2r_ce_split(split, root)
        eps, rep = r2r_ce_graph_episodes(split, root, max_len=max_text_len, graphs=graphs, on_error=on_error,
                                         episodes=ef)
        gt = ef.gt if use_gt else None
    elif source == "r2r":
        eps, rep = r2r_graph_episodes(split, root, max_len=max_text_len, graphs=graphs, on_error=on_error)
    else:
        raise ValueError(f"source must be 'r2r_ce' or 'r2r', got {source!r}")
    if limit is not None:
        eps = eps[:limit]
    return graph_episode_set(eps, max_text_len=max_text_len, gt=gt, root=root), rep


def graph_world_parts(
    episodes: EpisodeSet,
    batch_size: int,
    *,
    root: str | Path | None = None,
    feature_file: str | Path | None = None,
    rgb_dim: int = 8,
    max_candidates: int | None = None,
    waypoint_noise_m: float = 0.0,
    waypoint_dropout: float = 0.0,
) -> WorldParts:
    """The graph world's parts for ``episodes``: ``MP3DGraphSim`` over their scans, the view featuriser, the oracle
    waypoints and the edge-walking controller (moves on a graph walk edges; TopoNavEnv's default controller issues
    0.25 m FORWARD / 15° TURN actions)."""
    scans = sorted({s.rsplit("/", 1)[-1].removesuffix(".glb") for s in episodes.scene_ids})
    return WorldParts(
        sim=MP3DGraphSim(batch_size, scans=scans, root=root), episodes=episodes,
        featurizer=GraphViewFeaturizer(feature_file, rgb_dim=rgb_dim),
        waypoint_predictor=GraphOracleWaypoints(max_candidates=max_candidates, noise_m=waypoint_noise_m,
                                                dropout=waypoint_dropout),
        controller_factory=GraphController,
    )


def load_graph_world_split(cfg: EnvConfig, split: str) -> EpisodeSet:
    """The ``env.graph`` split (``source``, ``limit``) as an ``EpisodeSet`` (``WORLDS["r2r_graph"].load``)."""
    eset, report = load_graph_split(split, source=cfg.graph.source, max_text_len=cfg.max_text_len,
                                    limit=cfg.graph.limit)
    logger.info("r2r_graph %s: %s", split, report.summary())
    return eset


def graph_world(cfg: EnvConfig, split: EpisodeSet, index: Sequence[int]) -> WorldParts:
    """The parts that play ``split.episodes[index]`` (``WORLDS["r2r_graph"].build``)."""
    if not isinstance(split, EpisodeSet):
        raise TypeError("env.name=r2r_graph plays the R2R episodes of its data root; replacement episode records "
                         "(episodes=) are not supported on this world")
    index = list(index)
    episodes = split if index == list(range(len(split))) else split.subset(index)
    g = cfg.graph
    return graph_world_parts(episodes, cfg.num_envs, feature_file=g.feature_file, rgb_dim=g.rgb_dim,
                             max_candidates=g.max_candidates, waypoint_noise_m=g.waypoint_noise_m,
                             waypoint_dropout=g.waypoint_dropout)


def make_r2r_graph_env(
    split: str = "val_unseen",
    batch_size: int = 8,
    *,
    source: Literal["r2r_ce", "r2r"] = "r2r_ce",
    root: str | Path | None = None,
    episodes: EpisodeSet | None = None,
    feature_file: str | Path | None = None,
    rgb_dim: int = 8,
    max_candidates: int | None = None,
    waypoint_noise_m: float = 0.0,
    waypoint_dropout: float = 0.0,
    dims: ObsDims | None = None,
    max_steps: int = 15,
    limit: int | None = None,
    **env_kwargs,
) -> TopoNavEnv:
    """``TopoNavEnv`` over ``MP3DGraphSim`` for an R2R split (train / val_seen / val_unseen), without a config
    (``make_env({"name": "r2r_graph", ...})`` is the config route).

    The graph world has more candidates per step than the heatmap predictor (up to 13 neighbours), so the
    default ``dims`` hold 64 ghosts. Extra keyword arguments go to :class:`TopoNavEnv` (``schedule``,
    ``group_size``, ``seed``, ``back_algo``, ``reward``, ...); ``waypoint_aug=True`` turns on the oracle's
    noise / dropout.
    """
    dims = dims or ObsDims(max_text_len=80, max_visited=max(16, max_steps + 1), max_ghosts=64, max_ghost_obs=8)
    if episodes is None:
        episodes, rep = load_graph_split(split, source=source, root=root, max_text_len=dims.max_text_len, limit=limit)
        logger.info("r2r_graph %s: %s", split, rep.summary())
    p = graph_world_parts(episodes, batch_size, root=root, feature_file=feature_file, rgb_dim=rgb_dim,
                          max_candidates=max_candidates, waypoint_noise_m=waypoint_noise_m,
                          waypoint_dropout=waypoint_dropout)
    return TopoNavEnv(p.sim, p.episodes, p.featurizer, p.waypoint_predictor, dims=dims, max_steps=max_steps,
                      controller_factory=p.controller_factory, **env_kwargs)
