# @package env.reward
# The reference RFT reward (docs/reference.md §8.2): R = SPL + S + (1 - d/6), S at 1.5 m, the distance term unclipped.
name: r2r
success_distance: 1.5
dist_scale: 6.0
dist_clip: null
