# The embedded procedural house world (docs/architecture.md §3.1), the default. Schema: etp_rl.envs.config.EnvConfig;
# every key is a TopoNavEnv / component argument of the same name.
name: house
world: house_default    # a folder under envs/ with its manifest and generated episode files
dataset: r2r            # r2r: R2R-CE-like episodes | rxr: RxR-CE-like guide episodes (then use the rxr values below)
split: train            # train | val_seen | val_unseen
num_envs: 8             # B, env slots (a multiple of group_size)
max_steps: 15           # high-level step limit: 15 R2R, 25 RxR (reference max_traj_len)
schedule: shuffle       # shuffle (training) | sequential (evaluation: every episode exactly once)
group_size: 1           # G: slots sharing an episode at each reset (GRPO)
back_algo: teleport     # teleport (training, reference) | control (evaluation: walk the graph)
tryout: true            # tryout recovery when sliding is off (RxR eval)
waypoint_aug: false     # sample candidates inside their peak's 30-degree sector (reference: on for SFT/RFT)
stop_rule: in_place     # in_place | best_stop_node (reference; the policy must output stop_score [B])
success_distance: 3.0   # m, evaluation success radius
max_text_len: 80        # bert-base-uncased tokens
max_visited: 16         # Nv >= max_steps
max_ghosts: 48          # Ng ghost slots (consumed ones are reused)
max_ghost_obs: 8        # M (node, view) observations kept per ghost
max_path_len: 512       # low-level positions recorded per episode
map_backend: numba      # topological map: numba (kernels) | torch (readable reference); the same maps
sim:
  forward_step_m: 0.25
  turn_angle_deg: 15.0  # 30 for RxR-CE
  agent_radius_m: 0.10  # 0.18 for RxR-CE
  allow_sliding: true   # false for RxR-CE evaluation
  image_size: 64        # square RGB-D views
  hfov_deg: 90.0
  depth_max_m: 10.0
  renderer: numba       # numba (fused kernel, ~8x faster) | torch (eager); the same images
perception:
  rgb_encoder: fast     # fast (fixed colour layout + histogram projection) | efficientnet_lite0 (ImageNet)
  rgb_dim: 128          # Fr; null keeps EfficientNet's 1280-d features
  efficientnet_input_size: 224
  efficientnet_bf16: false           # EfficientNet on bfloat16 weights (benchmarks/bench_rgb_encoder.py)
  efficientnet_channels_last: false  # NHWC layout for EfficientNet (the same features)
  efficientnet_fused: true           # batch norm folded into the convolutions (the same features, ~2x faster)
  chunk: 96                          # views per RGB-encoder call
  device: cpu                        # where the RGB encoder runs: cpu | cuda | cuda:N (views move there and back)
  dedupe_views: false                # encode each distinct panorama of a batch once (GRPO groups repeat many)
  feature_cache: 0                   # panoramas whose features are kept across steps (LRU); 0 = off
waypoints:
  predictor: depth_geometric  # depth_geometric (no training) | learned (train with python -m etp_rl.nav.train_waypoints)
  checkpoint: null      # learned predictor weights; null = envs/<world>/waypoint_predictor.pt
  clearance_m: 0.25     # free space kept beyond a waypoint
  erode_bins: 2         # +-3-degree bins a direction must stay free over
  nms_angle_halfwidth: 8.0  # NMS half-width in angle bins (reference heatmap: 5)
expert:
  mode: r2r             # r2r: nearest-to-goal ghost (reference spl) | rxr: reference sub-goal (ndtw)
  stop_radius_m: 1.5    # STOP when the goal is geodesically closer than this
  expert_cost: goal_dist  # goal_dist (reference) | path_plus_goal
reward:
  name: r2r             # r2r: SPL + S + (1 - d/6) | rxr: nDTW + SDTW + (1 - d/6) + SPL_gt | success
  success_distance: 1.5 # reward success radius (reference 1.5; evaluation stays 3.0)
  dist_scale: 6.0
  dist_clip: null       # null = reference (unclipped); e.g. [-1, 1]
