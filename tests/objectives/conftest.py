"""One torch thread: the 2 shared cores stall on multi-threaded small ops."""

from __future__ import annotations

import torch

torch.set_num_threads(1)
