"""objectives layer (see docs/architecture.md §2): generic losses; nothing here imports navigation code."""

from __future__ import annotations

from .group_advantage import GroupAdvantage, GroupAdvantageOutput, GroupAdvantageTransform, group_advantage
from .grpo import DAPO, CISPOLoss, DAPOLoss, GRPOLoss

__all__ = [
    "DAPO",
    "CISPOLoss",
    "DAPOLoss",
    "GRPOLoss",
    "GroupAdvantage",
    "GroupAdvantageOutput",
    "GroupAdvantageTransform",
    "group_advantage",
]
