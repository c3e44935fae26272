"""sim layer (see DESIGN §2)."""

from __future__ import annotations

from etp_rl.sim.base import SimSettings, Simulator
from etp_rl.sim.house import HouseSim

BACKENDS: dict[str, type[Simulator]] = {"house": HouseSim}

__all__: list[str] = ["BACKENDS", "HouseSim", "SimSettings", "Simulator"]
