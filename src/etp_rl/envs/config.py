"""Typed schema of the ``env`` config group: field names = ``TopoNavEnv`` / component kwargs."""

from __future__ import annotations

from dataclasses import dataclass, field

from etp_rl.envs.mp3d_graph_config import GraphWorldConfig

__all__ = ["EnvConfig", "SimConfig", "PerceptionConfig", "WaypointConfig", "ExpertConfig", "RewardFnConfig"]


@dataclass
class SimConfig:
    """``SimSettings`` fields (defaults: R2R-CE, docs/conventions.md §3)."""

    forward_step_m: float = 0.25
    turn_angle_deg: float = 15.0
    """15 R2R-CE, 30 RxR-CE."""
    agent_radius_m: float = 0.10
    """0.10 R2R-CE, 0.18 RxR-CE."""
    allow_sliding: bool = True
    """False in RxR-CE evaluation (then tryout applies)."""
    image_size: int = 64
    hfov_deg: float = 90.0
    depth_max_m: float = 10.0
    renderer: str = "numba"
    """House world panorama renderer (a ``HouseSim`` argument, not a ``SimSettings`` field): numba (fused kernel,
    ~8x faster on CPU) | torch (eager torch); the same images (tests/sim/test_render_numba.py)."""


@dataclass
class PerceptionConfig:
    rgb_encoder: str = "fast"
    """fast | efficientnet_lite0 (ImageNet weights from the PyPI package)."""
    rgb_dim: int | None = 128
    """Feature size Fr; null keeps EfficientNet's raw 1280-d output."""
    efficientnet_input_size: int = 224
    """Side the views are resized to before EfficientNet (224 = its training size)."""
    efficientnet_bf16: bool = False
    """Run EfficientNet on a bfloat16 copy of its weights (features within ~1e-2 cosine distance of fp32)."""
    efficientnet_channels_last: bool = False
    """NHWC memory layout for EfficientNet and its input (the same features, another layout)."""
    efficientnet_fused: bool = True
    """Batch norm folded into EfficientNet's convolutions (``perception/efficientnet_fused.py``): the same
    features within float rounding, ~2x faster on a CPU; false runs the package's eager model."""
    chunk: int = 96
    """Views per RGB-encoder call (a B x 12 panorama batch is split into chunks of this many): small enough to
    stay in the CPU caches at 64², large enough to keep the convolutions efficient."""
    device: str = "cpu"
    """Where the RGB encoder runs: cpu | cuda | cuda:N (views go there, features come back to the CPU)."""
    dedupe_views: bool = False
    """Encode each distinct panorama of a step's batch once (GRPO groups repeat many: EfficientNet perception
    2.6x cheaper at ``rft=improved_long``, benchmarks/README.md §17); each copy gets its first occurrence's
    features."""
    feature_cache: int = 0
    """Panoramas whose features are kept across steps (LRU, keyed by a digest of the rendered views; 0 = off):
    each start is seen again by every selection evaluation, and GRPO re-samples train episodes
    (``perception/feature_cache.py``). It encodes each distinct panorama of a batch once, so ``dedupe_views`` is
    implied."""


@dataclass
class WaypointConfig:
    predictor: str = "depth_geometric"
    """depth_geometric | learned | graph_oracle (MP3D graph world)."""
    checkpoint: str | None = None
    """Learned predictor weights (``python -m etp_rl.nav.train_waypoints``); null = the default path."""
    clearance_m: float = 0.25
    erode_bins: int = 2
    nms_angle_halfwidth: float = 8.0


@dataclass
class ExpertConfig:
    mode: str = "r2r"
    """r2r (nearest-to-goal ghost, reference ``spl``) | rxr (reference-path sub-goal, ``ndtw``)."""
    stop_radius_m: float = 1.5
    expert_cost: str = "goal_dist"
    """goal_dist (reference) | path_plus_goal."""
    enabled: bool = True
    """False: the expert is not run and ``expert_action`` is 0 at every step (GRPO's rollouts never read it)."""


@dataclass
class RewardFnConfig:
    name: str = "r2r"
    """r2r (SPL + S + 1 − d/6) | rxr | success."""
    success_distance: float = 1.5
    """Reward success radius; reference 1.5 m (eval stays 3.0)."""
    dist_scale: float = 6.0
    dist_clip: list[float] | None = None
    """null = reference (unclipped)."""


@dataclass
class EnvConfig:
    name: str = "house"
    """World backend: house | r2r_graph (real R2R on the MP3D graphs)."""
    world: str = "house_default"
    """House world folder under envs/ (house backend)."""
    dataset: str = "r2r"
    """House episode style: r2r (R2R-CE-like) | rxr (RxR-CE-like guide episodes)."""
    split: str = "train"
    num_envs: int = 8
    """B, slots of the batched env (a multiple of group_size)."""
    max_steps: int = 15
    """15 R2R, 25 RxR."""
    schedule: str = "shuffle"
    """shuffle (training) | sequential (evaluation: every episode exactly once)."""
    group_size: int = 1
    back_algo: str = "teleport"
    """teleport (training, reference) | control (evaluation)."""
    tryout: bool = True
    waypoint_aug: bool = False
    stop_rule: str = "in_place"
    """in_place | best_stop_node (reference; the policy must output ``stop_score``)."""
    success_distance: float = 3.0
    max_text_len: int = 80
    max_visited: int = 16
    max_ghosts: int = 48
    max_ghost_obs: int = 8
    max_path_len: int = 512
    map_backend: str = "numba"
    """Topological map implementation: numba (kernels, default) | torch (the readable reference); the same maps
    (tests/nav/test_topo_map_backends.py)."""
    sim: SimConfig = field(default_factory=SimConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    waypoints: WaypointConfig = field(default_factory=WaypointConfig)
    expert: ExpertConfig = field(default_factory=ExpertConfig)
    reward: RewardFnConfig = field(default_factory=RewardFnConfig)
    graph: GraphWorldConfig = field(default_factory=GraphWorldConfig)
    """MP3D-graph world options (``name: r2r_graph``)."""
