"""Failure kinds of an evaluated episode (success radius 3 m, the evaluation's ``success_distance``).

| kind | rule |
|---|---|
| ``success`` | stopped within 3 m of the goal (SR = 1) |
| ``missed_stop`` | passed within 3 m at some point (OSR = 1) but did not stop there |
| ``stopped_early`` | never within 3 m, and the walked path is shorter than ``D0 - 3 m`` (see below) |
| ``never_near`` | never within 3 m although it walked at least ``D0 - 3 m``: it went elsewhere |

``D0`` is the geodesic distance start -> goal: a ``stopped_early`` agent stopped before it had walked far
enough to reach the goal's 3 m disc at all, whatever its direction. The kinds partition the episodes. A
geodesic distance drops by at most the length walked, so ``PL < D0 - 3 m`` implies "never within 3 m"; the
rule needs only the episode metrics and ``D0`` (:func:`start_distance`: the row's ``geodesic_distance``, else the
trace's ``start_distance``). Without ``D0`` an unsuccessful episode with OSR = 0 is ``never_near``.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["FAILURE_KINDS", "failure_kind", "start_distance"]

FAILURE_KINDS = {
    "success": "stopped within 3 m",
    "missed_stop": "passed within 3 m, did not stop",
    "stopped_early": "stopped too early",
    "never_near": "never came within 3 m",
}


def start_distance(row: dict[str, Any], trace: dict[str, Any] | None = None) -> float | None:
    """``D0`` of one episode: its ``episodes.jsonl`` row's ``geodesic_distance``, else its trace's
    ``start_distance`` (rows written before the field existed), else None."""
    d0 = row.get("geodesic_distance")
    if d0 is not None and not math.isnan(d0):
        return float(d0)
    return trace.get("start_distance") if trace else None


def failure_kind(row: dict[str, Any], start_distance: float | None, radius: float = 3.0) -> str:
    """The kind (a key of :data:`FAILURE_KINDS`) of one ``episodes.jsonl`` row."""
    if row["success"] >= 0.5:
        return "success"
    if row["oracle_success"] >= 0.5:
        return "missed_stop"
    if start_distance is not None and row["path_length"] < start_distance - radius:
        return "stopped_early"
    return "never_near"
