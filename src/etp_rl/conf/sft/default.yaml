# Values come from the typed schema etp_rl.config (base_sft); override here or on the command line.
defaults:
  - base_sft
  - _self_
