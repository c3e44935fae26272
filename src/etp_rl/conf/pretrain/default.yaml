# Values come from the typed schema etp_rl.config (base_pretrain); override here or on the command line.
defaults:
  - base_pretrain
  - _self_
