"""``make_env(cfg)``: build a ``TopoNavEnv`` from the ``env`` config group.

Worlds are picked from one dict, ``WORLDS[cfg.name]``, a :class:`~etp_rl.envs.world.WorldSpec`: it
reads the split, :func:`~etp_rl.envs.selection.select_episodes` picks the episodes to play (the same rule for
every world), and the spec builds the simulator and parts for them. ``sim=`` / ``episodes=`` arguments replace
the world's (tests, custom worlds).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import asdict, is_dataclass
from typing import Any

from omegaconf import DictConfig, OmegaConf

from etp_rl.data.episode import GTTrajectory, VLNEpisode
from etp_rl.data.vlnce_files import EpisodeFile
from etp_rl.envs.config import EnvConfig
from etp_rl.envs.contract import ObsDims
from etp_rl.envs.episode_tensors import EpisodeSet, Tokenizer
from etp_rl.envs.selection import EpisodeFilter, select_episodes
from etp_rl.envs.topo_nav import TopoNavEnv
from etp_rl.envs.world import WorldParts, WorldSpec
from etp_rl.nav.expert import Expert
from etp_rl.nav.waypoints import DepthGeometricPredictor
from etp_rl.perception import CachedFeaturizer, make_featurizer
from etp_rl.sim.base import SimSettings, Simulator

__all__ = ["make_env", "env_config", "WORLDS", "WorldParts", "WorldSpec", "make_sim_settings"]

log = logging.getLogger(__name__)

def env_config(cfg: Any = None, **overrides: Any) -> EnvConfig:
    """``cfg`` (EnvConfig, dict or DictConfig; None = defaults) merged onto the schema, plus ``overrides``."""
    base = OmegaConf.structured(EnvConfig)
    if cfg is not None:
        src = asdict(cfg) if is_dataclass(cfg) else cfg
        src = OmegaConf.to_container(src, resolve=True) if isinstance(src, DictConfig) else dict(src)
        base = OmegaConf.merge(base, src)
    if overrides:
        base = OmegaConf.merge(base, overrides)
    return OmegaConf.to_object(base)


def make_sim_settings(cfg: EnvConfig) -> SimSettings:
    s = cfg.sim
    return SimSettings(forward_step_m=s.forward_step_m, turn_angle_deg=s.turn_angle_deg,
                       agent_radius_m=s.agent_radius_m, allow_sliding=s.allow_sliding, image_size=s.image_size,
                       hfov_deg=s.hfov_deg, depth_max_m=s.depth_max_m)


def _records_world(cfg: EnvConfig, sim: Simulator, split: EpisodeFile, index: Sequence[int],
                   tokenizer: Tokenizer | None) -> WorldParts:
    """A world whose split is episode records (+ GT): tensorise the selected ones."""
    eps = [split.episodes[i] for i in index]
    return WorldParts(sim, EpisodeSet.build(eps, max_text_len=cfg.max_text_len, gt=split.gt, tokenizer=tokenizer))


def _house_load(cfg: EnvConfig, split: str) -> EpisodeFile:
    """The house world's generated episode file ``envs/<world>/<dataset>/<split>/...json.gz`` (+ GT)."""
    from etp_rl.data.vlnce_files import load_split  # noqa: PLC0415
    from etp_rl.sim.house import load_world  # noqa: PLC0415  (backend chosen at run time)

    root = load_world(cfg.world).root / cfg.dataset
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no {cfg.dataset!r} episodes for house world {cfg.world!r}; generate them "
                                "with the house world's episode generator (sim/house/world_generator.py)")
    return load_split(root, split, role="guide" if cfg.dataset == "rxr" else None)


def _house_build(cfg: EnvConfig, split: EpisodeFile, index: Sequence[int], tokenizer: Tokenizer | None) -> WorldParts:
    from etp_rl.sim.house import HouseSim  # noqa: PLC0415

    sim = HouseSim(cfg.world, cfg.num_envs, make_sim_settings(cfg), renderer=cfg.sim.renderer)
    return _records_world(cfg, sim, split, index, tokenizer)


def _graph_load(cfg: EnvConfig, split: str) -> EpisodeSet:
    from etp_rl.envs.mp3d_graph import load_graph_world_split  # noqa: PLC0415  (real data, loaded on demand)

    return load_graph_world_split(cfg, split)


def _graph_build(cfg: EnvConfig, split: Any, index: Sequence[int], tokenizer: Tokenizer | None) -> WorldParts:
    from etp_rl.envs.mp3d_graph import graph_world  # noqa: PLC0415

    return graph_world(cfg, split, index)


#: Every world ``env.name`` can name. Register another with ``WORLDS["mine"] = WorldSpec(load, build)``.
WORLDS: dict[str, WorldSpec] = {
    "house": WorldSpec(_house_load, _house_build),
    "r2r_graph": WorldSpec(_graph_load, _graph_build),
}


def _predictor(cfg: EnvConfig):
    w = cfg.waypoints
    if w.predictor == "depth_geometric":
        return DepthGeometricPredictor(clearance_m=w.clearance_m, erode_bins=w.erode_bins,
                                       nms_angle_halfwidth=w.nms_angle_halfwidth)
    if w.predictor == "learned":
        from etp_rl.nav.waypoints.learned import LearnedWaypointPredictor  # noqa: PLC0415

        return LearnedWaypointPredictor.load(w.checkpoint, world=cfg.world)
    if w.predictor == "graph_oracle":
        from etp_rl.nav.graph_oracle import GraphOracleWaypoints  # noqa: PLC0415

        return GraphOracleWaypoints(max_candidates=5)
    raise ValueError(f"env.waypoints.predictor={w.predictor!r}; choose depth_geometric, learned or graph_oracle")


def _first(*xs: Any) -> Any:
    """The first argument that is not None (None if all are); components may define ``__len__``."""
    return next((x for x in xs if x is not None), None)


def make_env(
    cfg: Any = None,
    *,
    worker_id: int = 0,
    num_workers: int = 1,
    seed: int | None = None,
    sim: Simulator | None = None,
    episodes: Sequence[VLNEpisode] | None = None,
    gt: Mapping[str, GTTrajectory] | None = None,
    featurizer=None,
    waypoint_predictor=None,
    tokenizer: Tokenizer | None = None,
    subset: str = "all",
    episode_filter: EpisodeFilter | None = None,
    max_episodes: int = -1,
    **overrides: Any,
) -> TopoNavEnv:
    """Build the env from the ``env`` config (see :class:`EnvConfig`); ``overrides`` are config fields.

    Args:
        cfg: the ``env`` group (EnvConfig / dict / DictConfig) or None for defaults.
        worker_id, num_workers: this process's share of the split and id space (multi-process collectors:
            ``create_env_kwargs=[{"worker_id": w, "num_workers": W}, ...]``).
        seed: env seed (default 0); each worker offsets its stream by its id.
        sim: use this simulator instead of the world's (``sim.batch_size`` must equal num_envs).
        episodes, gt: play these episode records (and GT, ``None``: none) instead of the world's split; with
            ``sim`` too, the world is not read at all (tests, custom worlds).
        featurizer, waypoint_predictor, tokenizer: replace the configured components.
        subset, episode_filter, max_episodes: which episodes to play (:func:`select_episodes`, the same for
            every world): the 90/10 train subset, a predicate on the ``VLNEpisode``, the first N (``<= 0``: all).

    Examples:
        >>> env = make_env({"split": "val_unseen", "num_envs": 4, "schedule": "sequential"})  # doctest: +SKIP
        >>> td = env.reset()
    """
    c = env_config(cfg, **overrides)
    spec = None
    if sim is None or episodes is None:
        if c.name not in WORLDS:
            raise ValueError(f"env.name={c.name!r} is not a known world; known: {sorted(WORLDS)}")
        spec = WORLDS[c.name]
    split = EpisodeFile(episodes=list(episodes), gt=gt) if episodes is not None else spec.load(c, c.split)
    index = select_episodes(split.episodes, subset=subset, episode_filter=episode_filter, max_episodes=max_episodes,
                            what=f"{c.name} split {c.split!r}")
    if spec is None:
        parts = _records_world(c, sim, split, index, tokenizer)
    else:
        parts = spec.build(c, split, index, tokenizer)
        if sim is not None:
            parts.sim = sim
    if parts.sim.batch_size != c.num_envs:
        raise ValueError(f"sim.batch_size={parts.sim.batch_size} != env.num_envs={c.num_envs}")
    feat = _first(featurizer, parts.featurizer)
    if feat is None:
        feat = make_featurizer(c.perception.rgb_encoder, rgb_dim=c.perception.rgb_dim,
                               efficientnet_input_size=c.perception.efficientnet_input_size,
                               efficientnet_bf16=c.perception.efficientnet_bf16,
                               efficientnet_channels_last=c.perception.efficientnet_channels_last,
                               efficientnet_fused=c.perception.efficientnet_fused, chunk=c.perception.chunk,
                               device=c.perception.device,  # the cache below finds a batch's repeats itself
                               dedupe=c.perception.dedupe_views and c.perception.feature_cache <= 0,
                               max_depth_m=c.sim.depth_max_m, seed=0)
    if c.perception.feature_cache > 0:
        feat = CachedFeaturizer(feat, c.perception.feature_cache)
    pred = _first(waypoint_predictor, parts.waypoint_predictor)
    if pred is None:
        pred = _predictor(c)
    dims = ObsDims(max_text_len=c.max_text_len, max_visited=c.max_visited, max_ghosts=c.max_ghosts,
                   max_ghost_obs=c.max_ghost_obs)
    r = c.reward
    if r.name in ("r2r", "rxr"):
        rkw = {"success_distance": r.success_distance, "dist_scale": r.dist_scale,
               "dist_clip": tuple(r.dist_clip) if r.dist_clip is not None else None}
    else:
        rkw = {}
    return TopoNavEnv(
        parts.sim, parts.episodes, feat, pred, dims=dims, max_steps=c.max_steps, schedule=c.schedule,
        group_size=c.group_size, worker_id=worker_id, num_workers=num_workers, seed=0 if seed is None else seed,
        back_algo=c.back_algo, tryout=c.tryout, waypoint_aug=c.waypoint_aug, stop_rule=c.stop_rule,
        expert=Expert(c.expert.mode, c.expert.stop_radius_m, c.expert.expert_cost) if c.expert.enabled else False,
        reward=r.name,
        reward_kwargs=rkw, success_distance=c.success_distance, max_path_len=c.max_path_len,
        controller_factory=parts.controller_factory, map_backend=c.map_backend,
    )
