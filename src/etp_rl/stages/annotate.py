"""Annotate house-world trajectories with the paper's pipeline (§III-A): six instructions each, task id 3.

    python -m etp_rl.stages.annotate --world house_default --episodes train.json.gz --out runs/annotate
    python -m etp_rl.stages.annotate ... --annotator gemini --cache runs/annotate/cache.sqlite  # needs a key

This thin stage wires HouseSim into the world-agnostic ``etp_rl.data.annotate``: it renders the 12-view
panoramas at the pipeline's headings (``render_fn``) and reads each composite's ground truth from the house
(room of the viewpoint, objects visible in the left/front/right views, doorways crossed) for the offline
annotator. It writes ``episodes.json.gz`` (one episode per instruction, task id 3), ``stats.json``,
``stats.md`` and optionally PNG composites.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
from pathlib import Path
from typing import Iterable, Iterator, Sequence

import numpy as np
import torch

from etp_rl.data.annotate import (
    AnnotateConfig,
    Landmark,
    TrajectoryInput,
    ViewpointTruth,
    annotate_trajectories,
    make_client,
    to_episodes,
    trajectory_headings,
)
from etp_rl.data.episode import VLNEpisode

__all__ = ["house_render_fn", "house_truth", "episode_inputs", "annotate_house", "main"]

log = logging.getLogger(__name__)
_SIDES = (("left", 3), ("front", 0), ("right", 9))  # panorama view index of each composite third


def house_render_fn(sim, image_size: int | None = None):
    """``render_fn(scene_id, positions [n,3], yaws [n]) -> [n,12,3,H,W]`` uint8 numpy, from a ``HouseSim``."""
    from etp_rl.sim.house.render import render_panorama
    from etp_rl.sim.house.scene import stack_scenes

    s = sim.settings

    def render(scene_id: str, positions: np.ndarray, yaws: np.ndarray) -> np.ndarray:
        n = len(positions)
        scene = stack_scenes([sim.assets(scene_id).tensors] * n)
        rgb, _ = render_panorama(scene, torch.as_tensor(positions, dtype=torch.float32),
                                 torch.as_tensor(yaws, dtype=torch.float32), width=image_size or s.image_size,
                                 hfov_deg=s.hfov_deg, sensor_height_m=s.sensor_height_m, depth_min_m=s.depth_min_m,
                                 depth_max_m=s.depth_max_m, num_views=12)
        return rgb.numpy()

    return render


def _label(name: str) -> str:
    return name.replace("_", " ")


def house_truth(sim, scene_id: str, positions: np.ndarray, yaws: np.ndarray, *, width: int = 32,
                min_cover: float = 0.12, max_dist_m: float = 5.0, per_side: int = 2) -> tuple[ViewpointTruth, ...]:
    """Ground truth of each composite: room, the objects covering >= ``min_cover`` of a view's columns within
    ``max_dist_m`` (largest first, ``per_side`` per view), and whether the move leaving it crosses a door."""
    from etp_rl.sim.house.render import visible_objects
    from etp_rl.sim.house.scene import stack_scenes

    a = sim.assets(scene_id)
    house = a.house
    n = len(positions)
    p = np.asarray(positions, dtype=np.float64)
    vis = visible_objects(stack_scenes([a.tensors] * n), torch.as_tensor(p, dtype=torch.float32),
                          torch.as_tensor(yaws, dtype=torch.float32), width=width).numpy()  # [n, 12*width, L]
    rooms = house.room_at(p[:, 0], p[:, 2])
    doors = {tuple(sorted(d.rooms)): d for d in house.doors}
    out = []
    for i in range(n):
        lms: list[Landmark] = []
        for side, v in _SIDES:
            cols = vis[i, v * width : (v + 1) * width]  # [width, L]
            ids, cover = np.unique(cols[cols >= 0], return_counts=True)
            order = np.argsort(-cover)
            kept = 0
            for j in order:
                o = house.objects[int(ids[j])]
                d = math.dist((p[i, 0], p[i, 2]), o.centre)
                if cover[j] < min_cover * width or d > max_dist_m or kept == per_side:
                    continue
                lms.append(Landmark(_label(o.category), side, o.colour, round(d, 2)))
                kept += 1
        door = False
        if i < n - 1 and rooms[i] != rooms[i + 1] and rooms[i] >= 0 and rooms[i + 1] >= 0:
            d = doors.get(tuple(sorted((int(rooms[i]), int(rooms[i + 1])))))
            door = d is not None and not d.is_opening
        room = _label(house.rooms[int(rooms[i])].type) if rooms[i] >= 0 else "hallway"
        out.append(ViewpointTruth(room=room, landmarks=tuple(lms), floor_change=0, through_door=door))
    return tuple(out)


def _yaw_of(q: Sequence[float]) -> float:
    return float(2.0 * math.atan2(q[1], q[3]))


def episode_inputs(episodes: Iterable[VLNEpisode], sim, *, with_truth: bool = True) -> Iterator[TrajectoryInput]:
    """One :class:`TrajectoryInput` per distinct trajectory of ``episodes`` (their ``reference_path``)."""
    seen = set()
    for e in episodes:
        key = (e.scene_id, str(e.trajectory_id))
        if key in seen:
            continue
        seen.add(key)
        if not e.reference_path or len(e.reference_path) < 2:
            raise ValueError(f"episode {e.episode_id}: the annotator needs a reference_path of >= 2 viewpoints")
        pos = np.asarray(e.reference_path, dtype=np.float64)
        yaw0 = _yaw_of(e.start_rotation)
        truth = None
        if with_truth:
            h = trajectory_headings(pos, yaw0)
            truth = house_truth(sim, e.scene_id, pos, h.yaws) if h.keep else None
        yield TrajectoryInput(traj_id=str(e.trajectory_id), scene_id=e.scene_id, positions=pos, start_yaw=yaw0,
                              truth=truth, source_instruction=e.instruction.instruction_text)


def annotate_house(episodes: Sequence[VLNEpisode], sim, client, out_dir: str | Path, *,
                   cfg: AnnotateConfig | None = None, image_size: int | None = None) -> dict:
    """Annotate ``episodes``' trajectories; write episodes.json.gz, stats.json/.md under ``out_dir``."""
    from etp_rl.data.vlnce_files import save_episodes

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cfg = cfg or AnnotateConfig()
    results, stats = annotate_trajectories(episode_inputs(episodes, sim), client,
                                           render_fn=house_render_fn(sim, image_size), cfg=cfg)
    eps = to_episodes(results)
    save_episodes(out / "episodes.json.gz", eps)
    (out / "stats.json").write_text(json.dumps(stats.as_dict(), indent=1))
    (out / "stats.md").write_text(stats.report())
    log.info("wrote %d episodes to %s\n%s", len(eps), out, stats.report())
    return stats.as_dict()


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description="Annotate house-world trajectories (paper §III-A).")
    ap.add_argument("--world", default="house_default")
    ap.add_argument("--episodes", required=True, help="episode file (.json.gz) whose reference paths to annotate")
    ap.add_argument("--out", required=True)
    ap.add_argument("--limit", type=int, default=None, help="annotate at most this many episodes")
    ap.add_argument("--annotator", choices=("local", "gemini"), default="local")
    ap.add_argument("--model", default="gemini-2.0-flash")
    ap.add_argument("--cache", default=None, help="SQLite response cache (default <out>/cache.sqlite)")
    ap.add_argument("--image-size", type=int, default=None, help="view size in pixels (default: the sim's)")
    ap.add_argument("--png", type=int, default=4, help="write the composites of this many trajectories as PNG")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--requests-per-minute", type=float, default=15.0)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    from etp_rl.data.vlnce_files import load_episodes
    from etp_rl.sim.house import HouseSim

    eps = load_episodes(args.episodes).episodes[: args.limit]
    sim = HouseSim(args.world)
    kw = {"seed": args.seed} if args.annotator == "local" else {"model": args.model,
                                                                 "requests_per_minute": args.requests_per_minute}
    client = make_client(args.annotator, cache_path=args.cache or Path(args.out) / "cache.sqlite", **kw)
    cfg = AnnotateConfig(seed=args.seed, png_dir=str(Path(args.out) / "png") if args.png else None,
                         png_limit=args.png)
    return annotate_house(eps, sim, client, args.out, cfg=cfg, image_size=args.image_size)


if __name__ == "__main__":
    main()
