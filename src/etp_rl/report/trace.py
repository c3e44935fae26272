"""Per-episode traces of an evaluation (``trace.jsonl`` beside ``episodes.jsonl``), for the HTML report.

One JSON object per finished episode: what the page needs beyond the episode metrics.

| key | meaning |
|---|---|
| ``episode_id``, ``scene_id``, ``instruction`` | the episode and its (possibly shuffled) instruction text |
| ``start_distance`` | geodesic distance start -> goal (m), ``D0`` of the failure kinds |
| ``goal`` | [x, y, z] |
| ``reference`` | [[x, y, z], ...] the GT / reference path |
| ``path`` | [[x, y, z, d], ...] the low-level path (first, last, <= ``max_points``), ``d`` to the goal |
| ``called_stop`` | the episode ended by the policy's STOP (false: the step limit forced it) |
| ``steps`` | one entry per high-level decision, see below |

A step: ``pos`` [x, y, z] and ``heading`` (yaw, rad) of the agent when deciding, ``dist`` its geodesic
distance to the goal, ``action`` (0 = STOP, else the index into ``cands`` + 1), ``expert`` (same, the expert's
choice), ``p_stop`` and ``cands`` [[x, z, heading_cw, p], ...]: the legal ghost candidates in world
coordinates, their clockwise angle from the agent's heading (rad, what the panorama mark uses) and the
policy's probability (``p`` and ``p_stop`` are null when the policy writes no ``logits``).

The agent's heading is not an observation; it is recovered from ``pos_fts`` (the clockwise angle of each node
from the heading, ``etp_rl.nav.topo_map``): heading = world yaw of another visited node + its angle. At the
first decision no other node exists: there the chosen ghost's angle and the next decision's position give it
(the episode's start yaw when the first decision is STOP).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase

from etp_rl.envs.contract import ACTION_MASK, EXPERT_ACTION, POS_FTS

__all__ = ["TraceWriter", "episode_trace"]

MAX_DIST = 30.0  # pos_fts distance scale (nav/topo_map.py)


def _r(x: float, nd: int = 2) -> float:
    return round(float(x), nd)


def _heading(pos_fts: torch.Tensor, cur: int, vis_pos: torch.Tensor, n_vis: int, fallback: float) -> float:
    """Agent yaw from the angle ``pos_fts`` gives a visited node of known position (index ``1 + slot``)."""
    cpos = vis_pos[cur]
    for v in range(n_vis):
        d = vis_pos[v] - cpos
        if v == cur or float(d[[0, 2]].norm()) < 0.2:
            continue
        f = pos_fts[1 + v]
        h = math.atan2(float(f[0]), float(f[1]))  # clockwise from the heading
        yaw_t = math.atan2(-float(d[0]), -float(d[2]))
        return (yaw_t + h) % (2 * math.pi)
    return fallback % (2 * math.pi)


def episode_trace(traj: TensorDictBase, slot: int, env, row: dict[str, Any], *, max_points: int = 120
                  ) -> dict[str, Any]:
    """The trace of the episode that just ended in batch row ``slot`` of the rollout ``traj`` [B,T] of ``env``
    (called before the env resets that row, while ``env.map`` and ``env.recorder`` still hold it)."""
    t_ep = traj[slot]
    done = t_ep["next", "done"].reshape(-1)
    T = int(done.float().argmax()) + 1
    E, ds = env.episodes, int(row["dataset_index"])
    ep = E.episodes[ds]
    Nv = env.dims.max_visited
    vis_pos = env.map.vis_pos[slot]
    n_vis = int(env.map.vis_n[slot])
    idx = torch.tensor([slot])
    goal = E.goal[ds]
    n = int(env.recorder.lengths[slot])
    dense = env.recorder.path[slot, :n]
    keep = torch.unique(torch.linspace(0, n - 1, min(n, max_points)).round().long())
    pts = dense[keep]
    cur_nodes = t_ep["graph", "current"][:T].long() - 1  # visited slot of the agent at each decision
    step_pos = vis_pos[cur_nodes]
    d_all = env.sim.geodesic_distance(idx, torch.cat([pts, step_pos])[None], goal[None])[0]
    d_path, d_step = d_all[: len(pts)], d_all[len(pts):]
    shortest = float(E.shortest[ds]) if not math.isnan(float(E.shortest[ds])) else float(d_path[0])
    logits = t_ep.get("logits", None)
    steps = []
    for t in range(T):
        mask = t_ep[ACTION_MASK][t]
        fts = t_ep[POS_FTS][t]
        cur = int(cur_nodes[t])
        a, x = int(t_ep["action"][t]), int(t_ep[EXPERT_ACTION][t])
        fallback = float(E.start_yaw[ds])
        if t == 0 and a > Nv and T > 1:  # first decision: where the chosen ghost led fixes the heading
            f, d = fts[a], step_pos[1] - step_pos[0]
            if float(d[[0, 2]].norm()) > 0.2:
                fallback = math.atan2(-float(d[0]), -float(d[2])) + math.atan2(float(f[0]), float(f[1]))
        head = _heading(fts, cur, vis_pos, n_vis, fallback) if t > 0 else fallback % (2 * math.pi)
        ghosts = [int(g) for g in mask[1 + Nv:].nonzero().flatten()]
        probs = None
        if logits is not None:
            lg = logits[t].float().masked_fill(~mask, float("-inf"))
            probs = torch.softmax(lg, -1)
        cpos = vis_pos[cur]
        cands = []
        for g in ghosts:
            f = fts[1 + Nv + g]
            h = math.atan2(float(f[0]), float(f[1])) % (2 * math.pi)
            dxz = float(f[4]) * MAX_DIST * float(f[3])  # |d| cos(elevation)
            yaw = head - h
            cands.append([_r(cpos[0] - math.sin(yaw) * dxz), _r(cpos[2] - math.cos(yaw) * dxz), _r(h, 3),
                          None if probs is None else _r(probs[1 + Nv + g], 3)])
        node_to_cand = {1 + Nv + g: k + 1 for k, g in enumerate(ghosts)}
        steps.append({"pos": [_r(v) for v in step_pos[t]], "heading": _r(head, 3), "dist": _r(d_step[t]),
                      "action": node_to_cand.get(a, 0), "expert": node_to_cand.get(x, 0),
                      "p_stop": None if probs is None else _r(probs[0], 3), "cands": cands})
    ref = E.ref[ds, : int(E.ref_len[ds])]
    return {
        "episode_id": ep.episode_id, "scene_id": ep.scene_id, "instruction": ep.instruction.instruction_text,
        "start_distance": _r(shortest), "goal": [_r(v) for v in goal],
        "reference": [[_r(v) for v in p] for p in ref],
        "path": [[_r(p[0]), _r(p[1]), _r(p[2]), _r(d)] for p, d in zip(pts, d_path)],
        "called_stop": not bool(t_ep["next", "truncated"].reshape(-1)[T - 1]),
        "steps": steps,
    }


class TraceWriter:
    """``trace(row, traj, env)`` for :func:`etp_rl.stages.common.evaluate`: appends each episode's trace to
    ``run_dir/trace.jsonl`` (a fresh file unless ``resume``, as ``episodes.jsonl``)."""

    def __init__(self, run_dir: str | Path, *, resume: bool = False, max_points: int = 120) -> None:
        self.path = Path(run_dir) / "trace.jsonl"
        self.max_points = max_points
        if not resume:
            self.path.unlink(missing_ok=True)

    def __call__(self, row: dict[str, Any], traj: TensorDictBase, env) -> None:
        tr = episode_trace(traj, int(row["_slot"]), env, row, max_points=self.max_points)
        with open(self.path, "a") as f:
            f.write(json.dumps(tr) + "\n")
