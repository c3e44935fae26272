# The house world's best GRPO recipe (benchmarks/README.md §1d): rft=improved, sampling temperature 0.5, the
# success-only reward, 800 iterations x 4 groups x G = 8 (25,600 rollouts), lr 5e-5 with a cosine decay, and one
# loss call per batch. best.pt is the final checkpoint (select_metric: last): picking by 150 val_seen episodes
# (one SR standard error ~0.04, above the gain) chose worse checkpoints. A command-line reward=... wins.
defaults:
  - improved
  - /reward@_global_.env.reward: success_only
  - _self_
num_iters: 800
num_groups: 4
temperature: 0.5
joint_update: true
eval_every: 50
eval_episodes: 150
select_metric: last
optim:
  lr: 5e-5
