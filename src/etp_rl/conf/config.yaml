# Root config. Groups mirror code layers (STYLE §6): stage, env, model (more are added per stage).
defaults:
  - stage: pretrain
  - env: house
  - model: tiny
  - _self_

seed: 0  # global seed: torch, numpy, python and the env's episode schedule
