# @package rft
# The paper's Table III "Sample Dropout" switch: dropout on while sampling the group rollouts.
dropout_in_sampling: true
