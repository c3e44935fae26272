"""collectors layer (see docs/architecture.md §2)."""

from __future__ import annotations

from .group_rollout import GroupRollout, flatten_trajectories, group_rollout

__all__ = ["GroupRollout", "flatten_trajectories", "group_rollout"]
