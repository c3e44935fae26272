"""Build the data-layer ``PathDescription`` of a path in a house: rooms, turns, doors, visible landmarks.

Visibility is decided by the renderer's own column rays (``render.visible_objects``): an object is a landmark
of a stretch of path only if it shows in enough panorama columns from points on that stretch, so whatever a
speaker names can be seen by the agent.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from etp_rl.data.annotate.records import Landmark, ViewpointTruth
from etp_rl.data.speakers.description import LandmarkMention, PathDescription, PathSegment, turn_class
from etp_rl.sim.house.layout import House
from etp_rl.sim.house.render import visible_objects
from etp_rl.sim.house.scene import SceneTensors, stack_scenes

__all__ = ["LANDMARK_WEIGHT", "densify", "describe_path", "heading_of"]

_STEP = 0.25
_COLS = 16  # columns per view for visibility (5.6 deg each)
_MIN_COLS = 3
_MAX_DIST = 4.5
_STOP_DIST = 1.6
# R2R train counts of the object words (docs/data.md) -> salience weights
LANDMARK_WEIGHT = {
    "table": 2758, "dining table": 2758, "coffee table": 1500, "bed": 1220, "chair": 799, "armchair": 700,
    "office chair": 400, "couch": 781, "sink": 676, "fireplace": 538, "rug": 424, "counter": 378, "desk": 349,
    "painting": 330, "mirror": 320, "window": 222, "plant": 190, "piano": 174, "tv": 150, "bookshelf": 150,
    "fridge": 200, "stove": 120, "toilet": 250, "bathtub": 200, "shower": 150, "wardrobe": 120, "nightstand": 80,
    "cabinet": 100, "washing machine": 120, "dryer": 80, "shelf": 100,
    # the r2r catalog's additions (sim/house/catalog.py FURNITURE_R2R)
    "kitchen island": 68, "stool": 30, "lamp": 57, "bench": 71, "dresser": 51, "column": 60, "ottoman": 20,
}
_NO_COLOUR = {"window", "mirror"}
_ONE_ROW: dict[int, tuple] = {}


def densify(path_xz: np.ndarray, step: float = _STEP) -> np.ndarray:
    """Resample a polyline [P,2] every ``step`` metres (keeping both ends)."""
    p = np.asarray(path_xz, np.float64)
    if len(p) < 2:
        return p.copy()
    seg = np.hypot(*np.diff(p, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(2, int(np.ceil(s[-1] / step)) + 1)
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, p[:, 0]), np.interp(t, s, p[:, 1])], 1)


def heading_of(d: np.ndarray) -> np.ndarray:
    """Habitat yaw of direction(s) (dx, dz): atan2(-dx, -dz)."""
    d = np.asarray(d, np.float64)
    return np.arctan2(-d[..., 0], -d[..., 1])


def _wrap(a: float) -> float:
    return float((a + math.pi) % (2 * math.pi) - math.pi)


def _visible(tensors: SceneTensors, pts: np.ndarray, yaws: np.ndarray) -> list[dict[int, int]]:
    """Per point: object index -> number of panorama columns it shows in."""
    key = id(tensors)
    if key not in _ONE_ROW or _ONE_ROW[key][0] is not tensors:
        _ONE_ROW.clear()
        _ONE_ROW[key] = (tensors, stack_scenes([tensors]))
    scene = _ONE_ROW[key][1].index(torch.zeros(len(pts), dtype=torch.long))
    pos = torch.zeros(len(pts), 3)
    pos[:, 0], pos[:, 2] = torch.from_numpy(pts[:, 0]).float(), torch.from_numpy(pts[:, 1]).float()
    seen = visible_objects(scene, pos, torch.from_numpy(np.asarray(yaws)).float(), width=_COLS)
    out = []
    for k in range(len(pts)):
        ids, counts = torch.unique(seen[k][seen[k] >= 0], return_counts=True)
        out.append(dict(zip(ids.tolist(), counts.tolist())))
    return out


def _mention(house: House, oi: int, p: np.ndarray, yaw: float) -> LandmarkMention:
    o = house.objects[oi]
    c = np.asarray(o.centre)
    rel = _wrap(float(heading_of(c - p)) - yaw)
    relation = "front" if abs(rel) < math.radians(35) else ("left" if rel > 0 else "right")
    return LandmarkMention(o.category, None if o.category in _NO_COLOUR else o.colour, relation,
                           float(np.hypot(*(c - p))), house.rooms[o.room].type)


def _box_dist(house: House, oi: int, p: np.ndarray) -> float:
    b = house.objects[oi].box
    dx = max(b[0] - p[0], 0.0, p[0] - b[3])
    dz = max(b[2] - p[1], 0.0, p[1] - b[5])
    return float(math.hypot(dx, dz))


def describe_path(house: House, tensors: SceneTensors, path_xz: np.ndarray, start_yaw: float,
                  reference_xz: np.ndarray | None = None) -> PathDescription:
    """Describe the walk along ``path_xz`` [P,2] starting with heading ``start_yaw``.

    ``reference_xz`` [n,2] (default: the path's own vertices) gives the viewpoints of the per-viewpoint form.
    """
    dense = densify(path_xz)
    if len(dense) < 2:
        raise ValueError("describe_path: the path needs at least two distinct points")
    d = np.diff(dense, axis=0)
    hd = heading_of(d)  # [M-1] heading of each dense step
    rooms = house.room_at(dense[:, 0], dense[:, 1])
    rooms = np.where(rooms < 0, np.maximum.accumulate(np.where(rooms >= 0, rooms, 0)), rooms)
    # runs of rooms; drop runs shorter than 0.75 m in the middle (door crossings, corner cuts)
    runs: list[list[int]] = []
    for i, r in enumerate(rooms):
        if runs and runs[-1][0] == r:
            runs[-1][2] = i
        else:
            runs.append([int(r), i, i])
    runs = [r for k, r in enumerate(runs) if k in (0, len(runs) - 1) or (r[2] - r[1] + 1) * _STEP >= 0.75]
    merged: list[list[int]] = []
    for r in runs:
        if merged and merged[-1][0] == r[0]:
            merged[-1][2] = r[2]
        else:
            merged.append(list(r))
    # visibility along the path, every ~1 m, looking along the path
    sample = np.unique(np.clip(np.r_[np.arange(0, len(dense), 4), len(dense) - 1], 0, len(dense) - 1))
    s_yaw = hd[np.clip(sample, 0, len(hd) - 1)]
    vis = _visible(tensors, dense[sample], s_yaw)
    lookahead = 4
    segments = []
    start_turn_rad = _wrap(float(np.mean(np.unwrap(hd[:lookahead]))) - start_yaw)
    for k, (room, i0, i1) in enumerate(merged):
        if k == 0:
            turn_rad = start_turn_rad
        else:
            before = np.unwrap(hd[max(0, i0 - lookahead): max(1, i0)])
            after = np.unwrap(hd[min(i0, len(hd) - 1): min(len(hd), i0 + lookahead)])
            turn_rad = _wrap(float(np.mean(after)) - float(np.mean(before)))
        prev = merged[k - 1][0] if k else None
        door = opening = False
        if prev is not None:
            p0 = dense[i0]
            for dd in house.doors:
                if set(dd.rooms) == {prev, room} and np.hypot(*(np.asarray(dd.centre) - p0)) < dd.width / 2 + 0.8:
                    door = door or not dd.is_opening
                    opening = opening or dd.is_opening
        best: dict[int, tuple[float, LandmarkMention]] = {}
        for si, sidx in enumerate(sample):
            if not (i0 <= sidx <= i1):
                continue
            for oi, cnt in vis[si].items():
                if cnt < _MIN_COLS or _box_dist(house, oi, dense[sidx]) > _MAX_DIST:
                    continue
                m = _mention(house, oi, dense[sidx], float(s_yaw[si]))
                same_room = house.objects[oi].room == room
                score = cnt * LANDMARK_WEIGHT.get(m.category, 100) * (2.0 if same_room else 0.5)
                if oi not in best or score > best[oi][0]:
                    best[oi] = (score, m)
        lms = tuple(m for _, m in sorted(best.values(), key=lambda t: -t[0]))
        segments.append(PathSegment(house.rooms[room].type, turn_class(turn_rad), turn_rad,
                                    float((i1 - i0) * _STEP), door, lms, opening))
    # stop landmark: a visible object close to the goal
    goal = dense[-1]
    gvis = _visible(tensors, goal[None], np.array([hd[-1]]))[0]
    cands = []
    for oi, cnt in gvis.items():
        dist = _box_dist(house, oi, goal)
        if cnt >= _MIN_COLS and dist <= _STOP_DIST and house.objects[oi].category not in ("painting", "window"):
            cands.append((LANDMARK_WEIGHT.get(house.objects[oi].category, 100) * cnt / (0.5 + dist), oi))
    stop = _mention(house, max(cands)[1], goal, float(hd[-1])) if cands else None
    viewpoints, rel_next, positions = _viewpoints(house, tensors, reference_xz if reference_xz is not None
                                                  else np.asarray(path_xz), start_yaw)
    return PathDescription(tuple(segments), turn_class(start_turn_rad), stop, house.rooms[int(rooms[-1])].type,
                           float(len(dense) - 1) * _STEP, viewpoints, rel_next, positions)


def _viewpoints(house: House, tensors: SceneTensors, ref: np.ndarray, start_yaw: float):
    """Per reference viewpoint: room, landmarks left/front/right of the direction to the next viewpoint."""
    ref = np.asarray(ref, np.float64)
    n = len(ref)
    yaws = np.empty(n)
    for i in range(n):
        yaws[i] = heading_of(ref[i + 1] - ref[i]) if i < n - 1 else (heading_of(ref[i] - ref[i - 1]) if n > 1 else 0)
    vis = _visible(tensors, ref, yaws)
    rooms = house.room_at(ref[:, 0], ref[:, 1])
    out = []
    for i in range(n):
        lms = []
        for oi, cnt in sorted(vis[i].items(), key=lambda t: -t[1]):
            if cnt < _MIN_COLS or _box_dist(house, oi, ref[i]) > _MAX_DIST:
                continue
            m = _mention(house, oi, ref[i], float(yaws[i]))
            rel = _wrap(float(heading_of(np.asarray(house.objects[oi].centre) - ref[i])) - yaws[i])
            if abs(rel) > math.radians(135):
                continue
            side = "front" if abs(rel) <= math.radians(45) else ("left" if rel > 0 else "right")
            lms.append(Landmark(m.category, side, m.colour, round(m.distance_m, 2)))
            if len(lms) == 4:
                break
        door = False
        if i < n - 1 and rooms[i] != rooms[i + 1]:
            door = any(set(dd.rooms) == {int(rooms[i]), int(rooms[i + 1])} and not dd.is_opening for dd in house.doors)
        room = house.rooms[int(rooms[i])].type if rooms[i] >= 0 else "hallway"
        out.append(ViewpointTruth(room, tuple(lms), 0, door))
    rel = []
    prev = start_yaw
    for i in range(n - 1):
        rel.append(_wrap(float(yaws[i]) - prev))
        prev = float(yaws[i])
    pos = tuple((float(x), 0.0, float(z)) for x, z in ref)
    return tuple(out), tuple(rel), pos
