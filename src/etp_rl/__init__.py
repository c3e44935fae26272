"""etp-rl: ETP-R1 graph-based VLN-CE navigation as a TorchRL stack."""

from __future__ import annotations

__version__ = "0.1.0"
__all__ = ["__version__"]
