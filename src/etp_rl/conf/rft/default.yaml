# Values come from the typed schema etp_rl.config (base_rft); override here or on the command line.
defaults:
  - base_rft
  - _self_
loss:
  aggregation: step_then_time   # the reference (docs/reference.md §8.3); the library default is step_mean
