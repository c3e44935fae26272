# Values come from the typed schema etp_rl.config (base_rft); override here or on the command line.
defaults:
  - base_rft
  - _self_
