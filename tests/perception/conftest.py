"""One torch thread: this machine's 2 cores are shared, and multi-threaded small ops then stall (~20x slower)."""

from __future__ import annotations

import torch

torch.set_num_threads(1)
