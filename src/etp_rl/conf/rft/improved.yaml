# Our improvements over the reference quirks (docs/reference.md, "Quirks and the option for each"): named options, not defaults.
defaults:
  - base_rft
  - _self_
rollout_grad_reduce: mean
dropout_in_sampling: false
dropout_in_frozen: false
loss:
  kl_estimator: exact
  aggregation: trajectory_mean
