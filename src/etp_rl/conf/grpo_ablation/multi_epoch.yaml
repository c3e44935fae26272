# @package rft
# The paper's Table III "+ Multi-Epoch Update": mu = 2 passes over each batch.
update_epochs: 2
