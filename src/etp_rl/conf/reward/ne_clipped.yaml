# @package env.reward
# The reference reward with its distance term clipped to [0, 1]: stopping 6 m or 30 m away is paid the same 0, so
# far-off stops no longer dominate the group's spread.
name: r2r
success_distance: 1.5
dist_scale: 6.0
dist_clip: [0.0, 1.0]
