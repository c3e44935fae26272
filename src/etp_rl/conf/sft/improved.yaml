# Our change to the reference DAgger (spec etpr1_reference §7): the student's actions are the planner's argmax,
# i.e. DAgger aggregates states of the policy that is deployed (greedy evaluation). The reference samples at
# T = 1; with a small planner those samples wander: on the house world the sampled-student DAgger lowered SPL
# below pretraining-only (val_unseen 0.262 vs 0.299; 0.302 with argmax, seed 0); once the teacher ratio hit 0 its
# val_seen paths grew from 14 m to 48-66 m (benchmarks/README.md, "Training results on the house world").
defaults:
  - base_sft
  - _self_
student_action: argmax
