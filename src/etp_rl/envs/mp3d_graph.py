"""``TopoNavEnv`` on the real Matterport3D graphs with real R2R instructions (DESIGN §3.2).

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
from pathlib import Path
from typing import Literal

import numpy as np
import torch

from etp_rl.data.episode import Goal, GTTrajectory, Instruction, VLNEpisode
from etp_rl.data.mp3d_connectivity import ScanGraph, load_scan_graph, scene_split
from etp_rl.data.r2r_graph import (
    GraphEpisode,
    MappingReport,
    r2r_ce_graph_episodes,
    r2r_ce_path,
    r2r_graph_episodes,
)
from etp_rl.envs.contract import ObsDims
from etp_rl.envs.episode_tensors import EpisodeSet, default_tokenizer
from etp_rl.envs.topo_nav import TopoNavEnv
from etp_rl.nav.graph_controller import GraphController
from etp_rl.nav.graph_oracle import GraphOracleWaypoints
from etp_rl.perception.graph_features import GraphViewFeaturizer
from etp_rl.sim.mp3d import MP3DGraphSim

__all__ = ["densify", "graph_episode_set", "load_graph_split", "make_r2r_graph_env", "make_r2r_graph_env_from_config"]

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
    reference when ``use_gt``); ``"r2r"`` uses the discrete R2R file (one episode per instruction).
    ``limit`` keeps the first episodes only (smoke tests).
    """
    graphs = {s: load_scan_graph(s, root) for s in scene_split(split, root)}
    if source == "r2r_ce":
        eps, rep = r2r_ce_graph_episodes(split, root, max_len=max_text_len, graphs=graphs, on_error=on_error)
    elif source == "r2r":
        eps, rep = r2r_graph_episodes(split, root, max_len=max_text_len, graphs=graphs, on_error=on_error)
    else:
        raise ValueError(f"source must be 'r2r_ce' or 'r2r', got {source!r}")
    if limit is not None:
        eps = eps[:limit]
    gt = None
    if use_gt and source == "r2r_ce" and r2r_ce_path(split, root, gt=True).is_file():
        from etp_rl.data.vlnce_files import load_gt

        gt = load_gt(r2r_ce_path(split, root, gt=True))
        missing = [e.episode_id for e in eps if str(e.episode_id) not in gt]
        if missing:
            raise KeyError(f"{r2r_ce_path(split, root, gt=True)}: no GT for {len(missing)} episodes, e.g. {missing[:5]}")
    return graph_episode_set(eps, max_text_len=max_text_len, gt=gt, root=root), rep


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
    """``TopoNavEnv`` over ``MP3DGraphSim`` for an R2R split (train / val_seen / val_unseen).

    The graph world has more candidates per step than the heatmap predictor (up to 13 neighbours), so the
    default ``dims`` hold 64 ghosts. Extra keyword arguments go to :class:`TopoNavEnv` (``schedule``,
    ``group_size``, ``seed``, ``back_algo``, ``reward``, ...); ``waypoint_aug=True`` turns on the oracle's
    noise / dropout.
    """
    dims = dims or ObsDims(max_text_len=80, max_visited=max(16, max_steps + 1), max_ghosts=64, max_ghost_obs=8)
    if episodes is None:
        episodes, rep = load_graph_split(split, source=source, root=root, max_text_len=dims.max_text_len, limit=limit)
        logger.info("r2r_graph %s: %s", split, rep.summary())
    scans = sorted({s.rsplit("/", 1)[-1].removesuffix(".glb") for s in episodes.scene_ids})
    sim = MP3DGraphSim(batch_size, scans=scans, root=root)
    feat = GraphViewFeaturizer(feature_file, rgb_dim=rgb_dim)
    pred = GraphOracleWaypoints(max_candidates=max_candidates, noise_m=waypoint_noise_m, dropout=waypoint_dropout)
    # moves on a graph walk edges (TopoNavEnv's default controller issues 0.25 m FORWARD / 15° TURN actions)
    return TopoNavEnv(sim, episodes, feat, pred, dims=dims, max_steps=max_steps, controller_factory=GraphController,
                      **env_kwargs)



def make_r2r_graph_env_from_config(cfg, *, worker_id: int = 0, num_workers: int = 1, seed: int | None = None,
                                   episodes: EpisodeSet | None = None) -> TopoNavEnv:
    """``make_r2r_graph_env`` from an ``EnvConfig`` (``env=r2r_graph``; ``make_env`` dispatches here).

    ``episodes`` replaces the split's episodes (e.g. a subset from :func:`subset_episode_set`)."""
    from etp_rl.nav.expert import Expert

    g, r = cfg.graph, cfg.reward
    dims = ObsDims(max_text_len=cfg.max_text_len, max_visited=cfg.max_visited, max_ghosts=cfg.max_ghosts,
                   max_ghost_obs=cfg.max_ghost_obs)
    rkw = ({"success_distance": r.success_distance, "dist_scale": r.dist_scale,
            "dist_clip": tuple(r.dist_clip) if r.dist_clip is not None else None} if r.name in ("r2r", "rxr") else {})
    return make_r2r_graph_env(
        cfg.split, cfg.num_envs, source=g.source, episodes=episodes, feature_file=g.feature_file, rgb_dim=g.rgb_dim,
        max_candidates=g.max_candidates, waypoint_noise_m=g.waypoint_noise_m, waypoint_dropout=g.waypoint_dropout,
        dims=dims, max_steps=cfg.max_steps, limit=g.limit, schedule=cfg.schedule, group_size=cfg.group_size,
        worker_id=worker_id, num_workers=num_workers, seed=0 if seed is None else seed, back_algo=cfg.back_algo,
        waypoint_aug=cfg.waypoint_aug, stop_rule=cfg.stop_rule,
        expert=Expert(cfg.expert.mode, cfg.expert.stop_radius_m, cfg.expert.expert_cost), reward=r.name,
        reward_kwargs=rkw, success_distance=cfg.success_distance, max_path_len=cfg.max_path_len,
        map_backend=cfg.map_backend,
    )
