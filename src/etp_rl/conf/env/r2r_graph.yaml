# Real R2R on the Matterport3D navigation graphs (docs/architecture.md §3.2). Needs the data root ($ETP_RL_DATA_ROOT or
# the default of etp_rl.paths.data_root(); check it with `python -m etp_rl.data.verify`). Blind by default: no images exist here.
name: r2r_graph
split: train            # train | val_seen | val_unseen (test has no ground truth)
max_steps: 15           # high-level step limit, R2R
max_text_len: 80        # bert-base-uncased tokens (ETPNav R2R BERT files use 80)
max_visited: 16
max_ghosts: 64          # graph nodes have up to 13 neighbours: more ghosts than the 5-candidate heatmap world
max_path_len: 512       # recorded low-level points (edges are sampled every 0.25 m)
waypoints:
  predictor: graph_oracle  # true neighbours as candidates (env.graph.* sets noise / dropout)
graph:
  source: r2r_ce          # r2r_ce: R2R-CE episodes mapped to viewpoints (val GT locations for nDTW) | r2r
  feature_file: null      # HDF5 {scan}_{viewpoint} -> [36|12, D]; null = blind geometric features only
  rgb_dim: 8              # width of the zero RGB features when feature_file is null
  max_candidates: null    # null = all neighbours
  waypoint_noise_m: 0.0   # candidate jitter std (m) when waypoint_aug is true
  waypoint_dropout: 0.0   # candidate drop probability when waypoint_aug is true
  limit: null             # first N episodes only (smoke runs); null = all
