"""nav layer (docs/architecture.md §2): waypoint predictors, topological map, controller, expert."""

from __future__ import annotations

from etp_rl.nav.waypoints import Candidates, DepthGeometricPredictor, WaypointPredictor

__all__ = ["Candidates", "DepthGeometricPredictor", "WaypointPredictor"]
