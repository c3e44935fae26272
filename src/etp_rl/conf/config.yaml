# Root config. Groups mirror code layers. Typed schemas live in etp_rl.config.
defaults:
  - stage: pipeline
  - env: house
  - model: tiny
  - pretrain: default
  - sft: default
  - rft: default
  # reward=<preset> replaces env.reward (conf/reward: reference, sr3, success_only, ne_clipped); it comes after
  # rft, so it wins over an rft preset's reward
  - reward: null
  - grpo_ablation: null  # <switch>: one of the paper's Table III GRPO settings on top of rft (conf/grpo_ablation)
  - eval: default
  - _self_

pipeline:
  stages: [pretrain, sft, rft]  # stage=pipeline runs these in order, each from the previous checkpoint
  eval_episodes: 50  # episodes of eval.split each stage's checkpoint is evaluated on (-1: all)

seed: 0  # global seed: torch, numpy, python and the env's episode schedule
init_from: null  # checkpoint file or run directory of the previous stage (null: from scratch / none)
resume: false  # continue this run directory's latest readable checkpoint (eval: its episodes.jsonl)
keep_checkpoints: 2  # ckpt_<iteration>.pt files kept beside best.pt (the newest; >= 1)
num_threads: null  # torch intra-op threads; null = torch's default. Use 1 when other jobs share the cores
# --- scale (docs/scale.md)
logger: []  # trackers beside metrics.jsonl (torchrl.record.loggers): any of [csv, tensorboard, wandb, mlflow]
trackers:
  project: etp-rl  # W&B project / MLflow experiment
  mlflow_uri: null  # MLflow tracking URI (null: a file store in <run>/trackers/mlruns)
  wandb_mode: null  # online | offline | disabled (null: W&B's default, or WANDB_MODE)
ray:  # sft.collector=ray
  address: null  # a running cluster (ray.init(address=...), e.g. auto or ray://head:10001); null: start a local one
  num_cpus: 2  # CPUs of that local cluster
  num_cpus_per_worker: 1  # Ray resources of each remote collector
  num_gpus_per_worker: null  # null: 1/num_collectors when device is CUDA, else 0
device: auto  # learner device: auto (CUDA when available) | cpu | cuda | cuda:N; envs, map and expert stay on the CPU
hydra:
  run:
    dir: runs/${stage.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: runs/multirun/${stage.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
