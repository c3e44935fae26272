"""Schema of the ``env.graph`` sub-group: options of the MP3D-graph world (``env=r2r_graph``)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["GraphWorldConfig"]


@dataclass
class GraphWorldConfig:
    source: str = "r2r_ce"
    """r2r_ce (R2R-CE episodes mapped to viewpoints; val GT locations for nDTW) | r2r (discrete R2R paths)."""
    feature_file: str | None = None
    """HDF5 view features, key ``{scan}_{viewpoint}`` -> [36 or 12, D]; null = blind (zero RGB features)."""
    rgb_dim: int = 8
    """Width of the zero RGB features when there is no feature file."""
    max_candidates: int | None = None
    """Oracle candidate slots; null = all neighbours (max degree 13)."""
    waypoint_noise_m: float = 0.0
    """Std of the candidate-position jitter when ``waypoint_aug`` is on."""
    waypoint_dropout: float = 0.0
    """Candidate drop probability when ``waypoint_aug`` is on."""
    limit: int | None = None
    """Keep only the first episodes of the split (smoke runs); null = all."""
