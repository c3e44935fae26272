# @package env.reward
# R = S: 1 when the agent stops within 3.0 m of the goal (the evaluation's SR), else 0. No distance or SPL term.
name: success
success_distance: 3.0
dist_scale: 6.0
dist_clip: null
