# @package rft
# The paper's Table III "Frozen Dropout" switch: dropout on inside the frozen parts during the update.
dropout_in_frozen: true
