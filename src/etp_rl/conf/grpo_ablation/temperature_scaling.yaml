# @package rft
# The paper's Table III "+ Temperature Scaling": sampling temperature linear from 2 to 1 over the iterations.
temperature: 2.0
temperature_end: 1.0
# A command-line rft.temperature=... wins over this file (Hydra applies overrides last): leave it out.
