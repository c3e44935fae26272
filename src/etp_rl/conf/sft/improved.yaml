# Our change to the reference DAgger (spec etpr1_reference §7): the student's actions are the planner's argmax,
# i.e. DAgger aggregates states of the policy that is deployed (greedy evaluation). The reference samples at
# T = 1; with a small planner those samples wander, and once the teacher ratio reaches 0 the sampled-student
# DAgger drove val_seen path lengths from 14 m to 48-66 m (benchmarks/README, "DAgger student actions").
defaults:
  - base_sft
  - _self_
student_action: argmax
