"""Named house worlds: ``envs/<world>/manifest.json`` (generator settings, seeds, split sizes).

A house is never stored: ``World.house("h0042")`` regenerates it deterministically from the manifest's seed
and the house index. Scene ids are ``"<world>/<house>"``, e.g. ``"house_default/h0042"``. Splits follow R2R:
``train`` and ``val_seen`` share the train houses, ``val_unseen`` uses held-out houses.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from etp_rl.paths import envs_root
from etp_rl.sim.house.house_generator import generate_house
from etp_rl.sim.house.layout import House

__all__ = ["SPLITS", "World", "load_world", "parse_scene_id"]

log = logging.getLogger(__name__)
SPLITS = ("train", "val_seen", "val_unseen")


@dataclass
class World:
    """A loaded world manifest. ``house_names[split]`` lists the house names (``"h0042"``) of a split."""

    name: str
    root: Path
    manifest: dict[str, Any]
    house_names: dict[str, list[str]] = field(default_factory=dict)
    _houses: dict[str, House] = field(default_factory=dict, repr=False)

    @property
    def grid_cell_m(self) -> float:
        return float(self.manifest["generator"].get("grid_cell_m", 0.1))

    def scene_ids(self, split: str) -> list[str]:
        """Scene ids (``"<world>/<house>"``) of ``split`` (train, val_seen, val_unseen)."""
        if split not in self.house_names:
            raise ValueError(f"world {self.name!r} has no split {split!r}; splits: {sorted(self.house_names)}")
        return [f"{self.name}/{h}" for h in self.house_names[split]]

    def house_index(self, house: str) -> int:
        if house not in self._all_names:
            raise ValueError(f"world {self.name!r} ({self.root / 'manifest.json'}) has no house {house!r}; "
                             f"houses are h0000..h{len(self._all_names) - 1:04d}")
        return self._all_names[house]

    @property
    def _all_names(self) -> dict[str, int]:
        names = self.house_names["train"] + self.house_names["val_unseen"]
        return {h: i for i, h in enumerate(names)}

    def house(self, house: str) -> House:
        """The house ``house`` (a name ``"h0042"`` or a scene id ``"<world>/h0042"``), generated once and cached."""
        if "/" in house:
            w, house = parse_scene_id(house)
            if w != self.name:
                raise ValueError(f"scene {w}/{house} is not in world {self.name!r}")
        if house not in self._houses:
            i = self.house_index(house)
            g = self.manifest["generator"]
            seed = int(g["seed"]) * 1_000_003 + i
            self._houses[house] = generate_house(f"{self.name}/{house}", seed, int(g.get("min_rooms", 4)),
                                                 int(g.get("max_rooms", 10)),
                                                 tuple(g.get("room_len_m", (2.7, 3.5))),
                                                 str(g.get("catalog", "default")))
        return self._houses[house]


def parse_scene_id(scene_id: str) -> tuple[str, str]:
    """``"house_default/h0042"`` -> ``("house_default", "h0042")``; a clear error otherwise."""
    parts = str(scene_id).split("/")
    if len(parts) != 2 or not parts[0] or not parts[1]:
        raise ValueError(f"house scene id must look like '<world>/<house>' (e.g. 'house_default/h0042'), got {scene_id!r}")
    return parts[0], parts[1]


def _available() -> list[str]:
    root = envs_root()
    return sorted(p.parent.name for p in root.glob("*/manifest.json")) if root.exists() else []


@lru_cache(maxsize=16)
def _load(path: str) -> World:
    p = Path(path)
    with open(p / "manifest.json") as fh:
        m = json.load(fh)
    try:
        n_train = int(m["splits"]["train"]["houses"])
        n_unseen = int(m["splits"]["val_unseen"]["houses"])
        m["generator"]["seed"]
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{p / 'manifest.json'}: missing or bad field {e} (need generator.seed, "
                         f"splits.train.houses, splits.val_unseen.houses)") from e
    train = [f"h{i:04d}" for i in range(n_train)]
    unseen = [f"h{i:04d}" for i in range(n_train, n_train + n_unseen)]
    return World(m.get("name", p.name), p, m, {"train": train, "val_seen": list(train), "val_unseen": unseen})


def load_world(name: str | Path) -> World:
    """Load a world by name (a folder under ``envs/``) or by a path to its folder."""
    p = Path(name)
    if not (p / "manifest.json").exists():
        p = envs_root() / str(name)
    if not (p / "manifest.json").exists():
        raise ValueError(f"unknown house world {str(name)!r}: no {p / 'manifest.json'}; "
                         f"available worlds under {envs_root()}: {_available()}")
    return _load(str(p.resolve()))
