# Our changes to the reference DAgger (docs/reference.md §7), both measured
# (benchmarks/README.md §1a and §2):
# - student_action: argmax. The student's actions are the planner's argmax, so DAgger aggregates states of the
#   policy that is deployed (greedy evaluation). The reference samples at T = 1; with a small planner those
#   samples wander (house, seed 0: val_unseen SPL 0.262 vs 0.302 with argmax).
# - teacher_min: 0.3. The reference cuts the teacher ratio to 0 once it is <= 0.15, and from then on the greedy
#   agent wanders (val_seen paths: R2R 12 m -> 40-87 m, house 15 m -> 20-41 m). Kept at >= 0.3 it does not, and
#   longer DAgger pays: with 400 iterations, house val_unseen SR 0.439 -> 0.508 (SPL 0.331 -> 0.394), R2R
#   0.313 -> 0.331.
#   At 200 iterations on the house world it gave no gain, so give it the longer budget.
# Runs from before teacher_min existed spelled this preset sft.student_action=argmax.
defaults:
  - base_sft
  - _self_
student_action: argmax
teacher_min: 0.3
