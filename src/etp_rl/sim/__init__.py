"""sim layer (see docs/architecture.md §2)."""

from __future__ import annotations

from etp_rl.sim.base import SimSettings, Simulator
from etp_rl.sim.house import HouseSim
from etp_rl.sim.mp3d import MP3DGraphSim

BACKENDS: dict[str, type[Simulator]] = {"house": HouseSim, "mp3d_graph": MP3DGraphSim}

__all__: list[str] = ["BACKENDS", "HouseSim", "MP3DGraphSim", "SimSettings", "Simulator"]
