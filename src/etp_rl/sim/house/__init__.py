"""The embedded procedural house world: floor plans, rendering, motion, geodesics, maps, episodes."""

from __future__ import annotations

from etp_rl.sim.house.geodesic import GeodesicGrid
from etp_rl.sim.house.house_generator import generate_house
from etp_rl.sim.house.house_sim import HEATMAP_ANGLES, HEATMAP_DISTANCES, RENDERERS, HouseAssets, HouseSim
from etp_rl.sim.house.layout import Door, House, HouseObject, Room
from etp_rl.sim.house.occupancy import OccupancyGrid, occupancy_grid
from etp_rl.sim.house.render import render_panorama
from etp_rl.sim.house.render_numba import render_panorama_numba
from etp_rl.sim.house.topdown import save_panorama_strip, save_topdown
from etp_rl.sim.house.world import SPLITS, World, load_world, parse_scene_id

__all__ = [
    "HEATMAP_ANGLES",
    "HEATMAP_DISTANCES",
    "RENDERERS",
    "SPLITS",
    "Door",
    "GeodesicGrid",
    "House",
    "HouseAssets",
    "HouseObject",
    "HouseSim",
    "OccupancyGrid",
    "Room",
    "World",
    "generate_house",
    "load_world",
    "occupancy_grid",
    "parse_scene_id",
    "render_panorama",
    "render_panorama_numba",
    "save_panorama_strip",
    "save_topdown",
]
