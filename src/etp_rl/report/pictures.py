"""The report's pictures: house floor plans (one PNG per scene), panorama strips re-rendered at the recorded
poses (house world), and the MP3D navigation graphs (node and edge lists, drawn by the page).

The house world is deterministic, so a panorama at a recorded (position, heading) is the one the agent saw:
the strips cost no evaluation time and are made only for the episodes the report shows them for.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import OmegaConf

__all__ = ["graph_map", "house_map", "house_sim", "panorama_strip"]

MARK_CHOSEN = (230, 30, 30)
MARK_EXPERT = (20, 170, 40)
MARK_CAND = (255, 210, 0)


def house_sim(config_yaml: str):
    """A one-slot ``HouseSim`` with the run's world and camera settings (``config.yaml`` text of the run)."""
    from etp_rl.envs.factory import env_config, make_sim_settings  # noqa: PLC0415
    from etp_rl.sim.house import HouseSim  # noqa: PLC0415

    c = env_config(OmegaConf.create(config_yaml).env)
    # radius 0: the recorded poses are rounded to 1 cm, which may put one within the agent radius of a wall
    # (the free-space check of reset); the pictures do not depend on the radius
    settings = dataclasses.replace(make_sim_settings(c), agent_radius_m=0.0)
    return HouseSim(c.world, 1, settings, renderer=c.sim.renderer)


def house_map(sim, scene_id: str, path: Path, px_per_m: float = 36.0) -> list[float]:
    """Floor plan of ``scene_id`` written to ``path`` (PNG); returns its extent ``[x0, x1, z0, z1]`` (m)."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    from etp_rl.sim.house.topdown import draw_house  # noqa: PLC0415

    house = sim.assets(scene_id).house
    W, D = house.size
    x0, x1, z0, z1 = -0.3, W + 0.3, -0.3, D + 0.3
    fig = plt.figure(figsize=((x1 - x0) * px_per_m / 100, (z1 - z0) * px_per_m / 100), dpi=100)
    ax = fig.add_axes((0, 0, 1, 1))
    draw_house(ax, house)
    ax.set_xlim(x0, x1)
    ax.set_ylim(z1, z0)
    ax.set_axis_off()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return [x0, x1, z0, z1]


def _view_column(h_cw: float, width: int) -> int:
    """Column of the 12-view strip (view 0 centred on the heading, then counter-clockwise, 30 deg each) at the
    clockwise angle ``h_cw`` (rad) from the heading."""
    ccw = (-np.degrees(h_cw)) % 360.0
    return int(((ccw + 15.0) % 360.0) / 360.0 * width) % width


def panorama_strip(sim, scene_id: str, steps: list[dict[str, Any]], path: Path) -> Path:
    """One row per decision: the 12 RGB views at the step's pose, the legal candidates marked (yellow), the
    expert's choice (green) and the chosen action (red; STOP: a red frame). Written as JPEG."""
    import torch  # noqa: PLC0415
    from PIL import Image, ImageDraw  # noqa: PLC0415

    rows = []
    for st in steps:
        pos = torch.tensor([st["pos"]], dtype=torch.float32)
        sim.reset([scene_id], pos, torch.tensor([st["heading"]], dtype=torch.float32))
        rgb, _ = sim.panorama(torch.tensor([0]))
        views = rgb[0].numpy().astype(np.uint8)  # [12,3,H,W]
        img = Image.fromarray(np.concatenate([v.transpose(1, 2, 0) for v in views], axis=1))
        W, H = img.size
        d = ImageDraw.Draw(img)
        for k, c in enumerate(st["cands"]):
            x = _view_column(c[2], W)
            chosen, expert = st["action"] == k + 1, st["expert"] == k + 1
            if expert:
                d.polygon([(x - 5, H - 1), (x + 5, H - 1), (x, H - 9)], fill=MARK_EXPERT)
            d.line([(x, 0), (x, H // 5 if not chosen else H - 10)], fill=MARK_CHOSEN if chosen else MARK_CAND,
                   width=3 if chosen else 2)
            if chosen:
                d.polygon([(x - 6, 0), (x + 6, 0), (x, 10)], fill=MARK_CHOSEN)
        if st["action"] == 0:
            d.rectangle([(0, 0), (W - 1, H - 1)], outline=MARK_CHOSEN, width=3)
        d.rectangle([(3, 3), (19, 16)], fill=(17, 24, 39))
        d.text((7, 4), str(len(rows) + 1), fill=(255, 255, 255))
        rows.append(np.asarray(img))
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.concatenate(rows, axis=0)).save(path, quality=82)
    return path


def graph_map(scan: str) -> dict[str, Any]:
    """The navigation graph of an MP3D scan: ``nodes`` [[x, y, z], ...] (floor), ``edges`` [[i, j], ...]."""
    from etp_rl.data.mp3d_connectivity import load_scan_graph  # noqa: PLC0415

    g = load_scan_graph(scan)
    i, j = np.nonzero(np.triu(g.adj))
    return {"nodes": np.round(g.floor_pos, 2).tolist(), "edges": np.stack([i, j], 1).tolist()}
