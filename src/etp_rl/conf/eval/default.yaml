# Values come from the typed schema etp_rl.config (base_eval); override here or on the command line.
defaults:
  - base_eval
  - _self_
