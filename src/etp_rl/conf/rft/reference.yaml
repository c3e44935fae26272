# The reference's GRPO budget (docs/reference.md §8): 500 iterations of 32 groups x 8 rollouts.
defaults:
  - base_rft
  - _self_
num_iters: 500
num_groups: 32
loss:
  aggregation: step_then_time   # the reference (docs/reference.md §8.3); the library default is step_mean
