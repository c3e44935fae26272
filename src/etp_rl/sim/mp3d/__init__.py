"""Real Matterport3D navigation graphs as a simulator backend (docs/architecture.md §3.2)."""

from __future__ import annotations

from etp_rl.data.mp3d_connectivity import (
    MissingDataError,
    ScanGraph,
    connectivity_dir,
    list_scans,
    load_scan_graph,
    scene_split,
)
from etp_rl.sim.mp3d.graph_sim import MP3DGraphSim, heading_to_yaw, yaw_to_target
from etp_rl.sim.mp3d.packed import PackedGraphs, scan_from_scene_id

__all__ = [
    "MP3DGraphSim",
    "MissingDataError",
    "PackedGraphs",
    "ScanGraph",
    "connectivity_dir",
    "heading_to_yaw",
    "list_scans",
    "load_scan_graph",
    "scan_from_scene_id",
    "scene_split",
    "yaw_to_target",
]
