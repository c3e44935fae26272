# @package env.reward
# The reference reward with the evaluation's success radius: S and SPL count at 3.0 m, as SR does.
name: r2r
success_distance: 3.0
dist_scale: 6.0
dist_clip: null
