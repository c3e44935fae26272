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

import numpy as np
import torch
from tensordict import TensorDictBase

from etp_rl.envs.contract import ACTION_MASK, EXPERT_ACTION, POS_FTS
from etp_rl.envs.topo_nav import CURRENT_NODE

__all__ = ["TraceWriter", "episode_trace"]

MAX_DIST = 30.0  # pos_fts distance scale (nav/topo_map.py)


def _r(x: float, nd: int = 2) -> float:
    return round(float(x), nd)


def _heading(pos_fts: np.ndarray, cur: int, vis_pos: np.ndarray, n_vis: int, fallback: float) -> float:
    """Agent yaw from the angle ``pos_fts`` gives a visited node of known position (index ``1 + slot``)."""
    cpos = vis_pos[cur]
    for v in range(n_vis):
        d = vis_pos[v] - cpos
        if v == cur or math.hypot(d[0], d[2]) < 0.2:
            continue
        f = pos_fts[1 + v]
        h = math.atan2(f[0], f[1])  # clockwise from the heading
        return (math.atan2(-d[0], -d[2]) + h) % (2 * math.pi)
    return fallback % (2 * math.pi)


def episode_trace(traj: TensorDictBase, slot: int, env, row: dict[str, Any], *, max_points: int = 120
                  ) -> dict[str, Any]:
    """The trace of the episode that just ended in batch row ``slot`` of the rollout ``traj`` [B,T] of ``env``
    (called before the env resets that row, while ``env.map`` and ``env.recorder`` still hold it)."""
    get = lambda k: traj.get(k)[slot]  # noqa: E731  (only the keys used: a whole row copies every feature)
    T = int(get(("next", "done")).reshape(-1).float().argmax()) + 1
    E, ds = env.episodes, int(row["dataset_index"])
    ep = E.episodes[ds]
    Nv = env.dims.max_visited
    vis_pos = env.map.vis_pos[slot]
    n = int(env.recorder.lengths[slot])
    keep = torch.unique(torch.linspace(0, n - 1, min(n, max_points)).round().long())
    pts = env.recorder.path[slot, :n][keep]
    cur_nodes = get(CURRENT_NODE)[:T].long() - 1  # visited slot of the agent at each decision
    step_pos = vis_pos[cur_nodes]
    d_all = env.sim.geodesic_distance(torch.tensor([slot]), torch.cat([pts, step_pos])[None],
                                      E.goal[ds][None])[0]
    d_path, d_step = d_all[: len(pts)].tolist(), d_all[len(pts):].tolist()
    shortest = float(E.shortest[ds])
    shortest = d_path[0] if math.isnan(shortest) else shortest
    mask = get(ACTION_MASK)[:T]
    probs = None
    if "logits" in traj.keys():
        probs = torch.softmax(get("logits")[:T].float().masked_fill(~mask, float("-inf")), -1).numpy()
    fts, mask = get(POS_FTS)[:T].numpy().astype(np.float64), mask.numpy()
    actions, experts = get("action")[:T].tolist(), get(EXPERT_ACTION)[:T].tolist()
    vp, sp = vis_pos.numpy().astype(np.float64), step_pos.numpy().astype(np.float64)
    n_vis = int(env.map.vis_n[slot])
    steps = []
    for t in range(T):
        cur, a, x = int(cur_nodes[t]), actions[t], experts[t]
        head = float(E.start_yaw[ds])
        if t == 0 and a > Nv and T > 1:  # first decision: where the chosen ghost led fixes the heading
            d = sp[1] - sp[0]
            if math.hypot(d[0], d[2]) > 0.2:
                head = math.atan2(-d[0], -d[2]) + math.atan2(fts[0, a, 0], fts[0, a, 1])
        head = _heading(fts[t], cur, vp, n_vis, head) if t > 0 else head % (2 * math.pi)
        ghosts = (np.nonzero(mask[t, 1 + Nv:])[0] + 1 + Nv).tolist()
        f = fts[t, ghosts]  # [G,7]
        h = np.arctan2(f[:, 0], f[:, 1]) % (2 * math.pi)
        dxz = f[:, 4] * MAX_DIST * f[:, 3]  # |d| cos(elevation)
        cx, cz = sp[t, 0] - np.sin(head - h) * dxz, sp[t, 2] - np.cos(head - h) * dxz
        p = probs[t, ghosts].round(3).tolist() if probs is not None else [None] * len(ghosts)
        cands = [[round(float(a_), 2), round(float(b_), 2), round(float(c_), 3), q]
                 for a_, b_, c_, q in zip(cx, cz, h, p)]
        node_to_cand = {g: k + 1 for k, g in enumerate(ghosts)}
        steps.append({"pos": [_r(v) for v in sp[t]], "heading": _r(head, 3), "dist": _r(d_step[t]),
                      "action": node_to_cand.get(a, 0), "expert": node_to_cand.get(x, 0),
                      "p_stop": None if probs is None else _r(probs[t, 0], 3), "cands": cands})
    ref = E.ref[ds, : int(E.ref_len[ds])].tolist()
    return {
        "episode_id": ep.episode_id, "scene_id": ep.scene_id, "instruction": ep.instruction.instruction_text,
        "start_distance": _r(shortest), "goal": [_r(v) for v in E.goal[ds].tolist()],
        "reference": [[_r(v) for v in q] for q in ref],
        "path": [[_r(q[0]), _r(q[1]), _r(q[2]), _r(d)] for q, d in zip(pts.tolist(), d_path)],
        "called_stop": not bool(get(("next", "truncated")).reshape(-1)[T - 1]),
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
