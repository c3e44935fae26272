"""Waypoint predictors with one interface (``WaypointPredictor``)."""

from __future__ import annotations

from etp_rl.nav.waypoints.base import (
    DIST_BIN_M, MAX_CANDIDATES, NUM_ANGLE_BINS, NUM_DIST_BINS, Candidates, WaypointPredictor,
    bins_to_candidates, candidate_world_positions,
)
from etp_rl.nav.waypoints.depth_geometric import (
    DepthGeometricPredictor, free_range_per_angle, heatmap_from_free_range,
)
from etp_rl.nav.waypoints.learned import LearnedWaypointPredictor, WaypointNet
from etp_rl.nav.waypoints.nms import nms_peaks, sample_in_sector

__all__ = [
    "Candidates", "WaypointPredictor", "DIST_BIN_M", "MAX_CANDIDATES", "NUM_ANGLE_BINS", "NUM_DIST_BINS",
    "bins_to_candidates", "candidate_world_positions", "DepthGeometricPredictor", "free_range_per_angle",
    "heatmap_from_free_range", "nms_peaks", "sample_in_sector", "LearnedWaypointPredictor", "WaypointNet",
]
