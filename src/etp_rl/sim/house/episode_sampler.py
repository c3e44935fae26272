"""Episode generation in the house world: R2R-style (shortest paths, 5-20 m) and RxR-style (longer, through an
intermediate room, not the shortest path), with reference paths, GT follower trajectories and instructions.

Splits follow R2R: ``train`` and ``val_seen`` draw new episodes in the train houses (different seeds),
``val_unseen`` in held-out houses. Goals are reachable by construction (drawn from the start's connected free
space with a finite geodesic distance); unreachable goals are never chosen.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import torch

from etp_rl.data.episode import Goal, GTTrajectory, Instruction, VLNEpisode
from etp_rl.data.speakers.description import PathDescription
from etp_rl.sim.base import MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT, SimSettings
from etp_rl.sim.house.describe import describe_path, heading_of
from etp_rl.sim.house.house_sim import HouseAssets, HouseSim
from etp_rl.sim.house.motion import step_motion

__all__ = [
    "EpisodeDraft",
    "draw_r2r",
    "draw_rxr",
    "follow_paths",
    "make_episodes",
    "reference_points",
    "yaw_to_quat",
]

log = logging.getLogger(__name__)

# R2R-CE val_unseen geodesic distances: mean 8.9 m, 5th-95th percentile 5.3-14.1 m (spec, issue 3)
_R2R_MEAN, _R2R_SD = 9.0, 2.8


@dataclass
class EpisodeDraft:
    """A drawn episode before instructions: path [P,2] xz, reference points [n,2], start yaw, geodesic."""

    scene_id: str
    start: np.ndarray
    goal: np.ndarray
    start_yaw: float
    path: np.ndarray
    reference: np.ndarray
    geodesic_m: float
    style: str


def yaw_to_quat(yaw: float) -> tuple[float, float, float, float]:
    """Yaw-only quaternion [x, y, z, w] = [0, sin(yaw/2), 0, cos(yaw/2)] (docs/conventions.md §0)."""
    return (0.0, math.sin(yaw / 2), 0.0, math.cos(yaw / 2))


def _path_length(p: np.ndarray) -> float:
    return float(np.hypot(*np.diff(p, axis=0).T).sum()) if len(p) > 1 else 0.0


def reference_points(path: np.ndarray, geo, spacing_m: float = 2.0, min_points: int = 3, max_points: int = 8,
                     merge_m: float = 1.2) -> np.ndarray:
    """R2R-like reference path (viewpoints along the path, both ends included, consecutive ones in line of sight).

    Start from the path's corners, drop corners closer than ``merge_m`` to the previous kept point where the
    neighbours still see each other, then split the longest legs until there are
    ``clip(round(L / spacing_m) + 1, min_points, max_points)`` points (R2R: ~5.9 points for ~8.9 m).
    """
    pts = [np.asarray(p, np.float64) for p in path]
    kept = [pts[0]]
    for k in range(1, len(pts) - 1):
        if np.hypot(*(pts[k] - kept[-1])) < merge_m and geo.is_free_segment(kept[-1], pts[k + 1]):
            continue
        kept.append(pts[k])
    kept.append(pts[-1])
    if len(kept) > 2 and np.hypot(*(kept[-1] - kept[-2])) < 0.5 * merge_m and geo.is_free_segment(kept[-3], kept[-1]):
        kept.pop(-2)
    target = int(np.clip(round(_path_length(np.asarray(kept)) / spacing_m) + 1, min_points, max_points))
    while len(kept) < target:
        legs = [np.hypot(*(kept[i + 1] - kept[i])) for i in range(len(kept) - 1)]
        i = int(np.argmax(legs))
        kept.insert(i + 1, 0.5 * (kept[i] + kept[i + 1]))
    return np.asarray(kept)


def _main_cells(sim: HouseSim, scene_id: str, min_clearance: float) -> np.ndarray:
    a = sim.assets(scene_id)
    main = sim._main_component(scene_id)
    return np.nonzero(main & (a.grid.clearance.reshape(-1) >= min_clearance))[0]


def _cell_xz(a: HouseAssets, cells: np.ndarray) -> np.ndarray:
    i, j = np.divmod(cells, a.grid.shape[1])
    x, z = a.grid.centre_of(i, j)
    return np.stack([x, z], -1)


def draw_r2r(sim: HouseSim, scene_id: str, rng: np.random.Generator, min_m: float = 5.0, max_m: float = 20.0,
             tries: int = 20, mean_m: float = _R2R_MEAN, sd_m: float = _R2R_SD) -> EpisodeDraft | None:
    """An R2R-style episode: a goal with clearance, a start at a geodesic distance drawn from
    ``N(mean_m, sd_m)`` clipped to ``[min_m, max_m]`` (the nearest available one), the shortest path."""
    a = sim.assets(scene_id)
    geo = a.geodesic(sim.settings.agent_radius_m)
    cells = _main_cells(sim, scene_id, 0.45)
    for _ in range(tries):
        goal = _cell_xz(a, cells[rng.integers(len(cells))][None])[0]
        d, _ = geo.field(goal)
        dc = d[cells]
        ok = np.isfinite(dc) & (dc >= min_m) & (dc <= max_m)
        if not ok.any():
            continue
        target = float(np.clip(rng.normal(mean_m, sd_m), min_m, max_m))
        cand = cells[ok]
        dd = dc[ok]
        near = np.nonzero(np.abs(dd - target) <= max(0.3, np.abs(dd - target).min() + 1e-6))[0]
        start = _cell_xz(a, cand[near[rng.integers(len(near))]][None])[0]
        path = geo.shortest_path(start, goal)
        if len(path) < 2:
            continue
        g = float(geo.distance(start[None], goal)[0])
        return EpisodeDraft(scene_id, start, goal, float(rng.uniform(0, 2 * math.pi)), path,
                            reference_points(path, geo), g, "r2r")
    return None


def draw_rxr(sim: HouseSim, scene_id: str, rng: np.random.Generator, min_m: float = 8.0, max_m: float = 30.0,
             tries: int = 80) -> EpisodeDraft | None:
    """An RxR-style episode: start -> a point in another room -> goal, at least 20% longer than the shortest path."""
    a = sim.assets(scene_id)
    geo = a.geodesic(sim.settings.agent_radius_m)
    cells = _main_cells(sim, scene_id, 0.45)
    xz = _cell_xz(a, cells)
    room = a.house.room_at(xz[:, 0], xz[:, 1])
    for _ in range(tries):
        s, v, g = rng.integers(len(cells), size=3)
        if len({int(room[s]), int(room[v]), int(room[g])}) < 3:
            continue
        p1 = geo.shortest_path(xz[s], xz[v])
        p2 = geo.shortest_path(xz[v], xz[g])
        if len(p1) < 2 or len(p2) < 2:
            continue
        path = np.concatenate([p1, p2[1:]], 0)
        L = _path_length(path)
        gd = float(geo.distance(xz[s][None], xz[g])[0])
        if not (min_m <= L <= max_m) or not np.isfinite(gd) or L < 1.2 * gd:
            continue
        return EpisodeDraft(scene_id, xz[s], xz[g], float(rng.uniform(0, 2 * math.pi)), path,
                            reference_points(path, geo, spacing_m=2.4, max_points=12), gd, "rxr")
    return None


def follow_paths(sim: HouseSim, scene_id: str, drafts: list[EpisodeDraft], max_steps: int = 500,
                 reach_m: float = 0.2) -> list[GTTrajectory | None]:
    """Shortest-path-follower GT trajectories (batched over drafts): aim at a carrot up to 0.8 m ahead on the
    path (the farthest one in line of sight), turn toward it when it is more than half a turn off, else step
    forward; STOP within ``reach_m`` of the goal. None where it does not arrive within ``max_steps``."""
    if not drafts:
        return []
    s: SimSettings = sim.settings
    a = sim.assets(scene_id)
    geo = a.geodesic(s.agent_radius_m)
    K = len(drafts)
    rects = torch.from_numpy(a.rects).float()[None].expand(K, -1, -1)
    valid = torch.ones(rects.shape[:2], dtype=torch.bool)
    pos = torch.zeros(K, 3)
    pos[:, 0] = torch.tensor([d.start[0] for d in drafts], dtype=torch.float32)
    pos[:, 2] = torch.tensor([d.start[1] for d in drafts], dtype=torch.float32)
    yaw = torch.tensor([d.start_yaw for d in drafts], dtype=torch.float32)
    arc = [np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(d.path, axis=0).T))]) for d in drafts]
    progress = np.zeros(K)  # arc length reached along each path (monotone)
    done = torch.zeros(K, dtype=torch.bool)
    actions: list[list[int]] = [[] for _ in range(K)]
    locs: list[list[tuple]] = [[(float(pos[k, 0]), 0.0, float(pos[k, 2]))] for k in range(K)]
    half = math.radians(s.turn_angle_deg) / 2 + 1e-3
    for _ in range(max_steps):
        if bool(done.all()):
            break
        act = torch.zeros(K, dtype=torch.long)
        pnp = pos.numpy()
        for k in torch.nonzero(~done).squeeze(1).tolist():
            p, sk = drafts[k].path, arc[k]
            here = pnp[k, [0, 2]]
            goal = p[-1]
            if np.hypot(*(goal - here)) < reach_m + 1e-6:
                act[k] = STOP
                continue
            # project onto the path near the current progress, then aim at a carrot 0.8 m further on
            ts = np.linspace(progress[k], min(sk[-1], progress[k] + 1.5), 16)
            cand = np.stack([np.interp(ts, sk, p[:, 0]), np.interp(ts, sk, p[:, 1])], 1)
            progress[k] = ts[int(np.argmin(np.hypot(*(cand - here).T)))]
            for ahead in (0.8, 0.5, 0.3, 0.15):  # the farthest carrot in line of sight (never cut a corner)
                tc = min(sk[-1], progress[k] + ahead)
                tgt = np.array([np.interp(tc, sk, p[:, 0]), np.interp(tc, sk, p[:, 1])])
                if geo.is_free_segment(here, tgt):
                    break
            if tc >= sk[-1] - 1e-9:
                tgt = goal
            rel = (float(heading_of(tgt - here)) - float(yaw[k]) + math.pi) % (2 * math.pi) - math.pi
            act[k] = MOVE_FORWARD if abs(rel) <= half else (TURN_LEFT if rel > 0 else TURN_RIGHT)
        active = ~done
        new_pos, new_yaw, _ = step_motion(rects, valid, pos, yaw, act, forward_step_m=s.forward_step_m,
                                          turn_angle_deg=s.turn_angle_deg, radius=s.agent_radius_m,
                                          allow_sliding=True)
        for k in torch.nonzero(active).squeeze(1).tolist():
            actions[k].append(int(act[k]))
            if act[k] == STOP:
                done[k] = True
            elif act[k] == MOVE_FORWARD:
                locs[k].append((float(new_pos[k, 0]), 0.0, float(new_pos[k, 2])))
        pos = torch.where(active[:, None], new_pos, pos)
        yaw = torch.where(active, new_yaw, yaw)
    out: list[GTTrajectory | None] = []
    for k in range(K):
        if not done[k]:
            out.append(None)
            continue
        rl = tuple(tuple(round(v, 3) for v in p) for p in locs[k])
        out.append(GTTrajectory(tuple(actions[k]), sum(1 for x in actions[k] if x == MOVE_FORWARD), rl))
    return out


def make_episodes(sim: HouseSim, drafts: list[EpisodeDraft], gts: list[GTTrajectory | None], speaker,
                  rng: np.random.Generator, first_id: int, rxr_ids: bool = False
                  ) -> tuple[list[VLNEpisode], dict[str, GTTrajectory], list[PathDescription]]:
    """Describe each draft, speak its instruction and build the R2R-CE (or RxR-CE: str ids) records."""
    eps, gt, descs = [], {}, []
    eid = first_id
    for d, g in zip(drafts, gts):
        if g is None:
            continue
        a = sim.assets(d.scene_id)
        desc = describe_path(a.house, a.tensors, d.path, d.start_yaw, d.reference)
        text = speaker.speak(desc, rng)
        task_id = 2 if d.style == "rxr" else 1
        ref = tuple((round(float(x), 3), 0.0, round(float(z), 3)) for x, z in d.reference)
        goal = (round(float(d.goal[0]), 3), 0.0, round(float(d.goal[1]), 3))
        start = (round(float(d.start[0]), 3), 0.0, round(float(d.start[1]), 3))
        key: int | str = f"{eid:06d}" if rxr_ids else eid
        instr = Instruction(text, None, instruction_id=str(eid) if rxr_ids else None,
                            language="en-US" if rxr_ids else None)
        info = {"geodesic_distance": round(d.geodesic_m, 3), "path_length": round(_path_length(d.path), 3),
                "rooms": list(desc.rooms)}
        eps.append(VLNEpisode(key, key, d.scene_id, start, yaw_to_quat(d.start_yaw), instr, (Goal(goal, 3.0),),
                              ref, info, task_id))
        gt[str(key)] = g
        descs.append(desc)
        eid += 1
    return eps, gt, descs
