"""The expert (teacher) on the current topological map (docs/reference.md §7, docs/conventions.md §5.4).

* geodesic agent→goal < ``stop_radius_m`` (1.5 m) → STOP (action 0);
* no ghost → STOP (the env only allows STOP then; the reference labels −100 and force-stops);
* ``mode="r2r"`` (reference ``spl``): the ghost whose stored real position is geodesically nearest the goal;
  ``expert_cost="path_plus_goal"`` adds the graph distance to reach the ghost (the reference ignores it);
* ``mode="rxr"`` (reference ``ndtw``): the ghost nearest the current reference sub-goal. The sub-goal tracker
  keeps a progress pointer along the reference locations: among points within 3.0 m geodesic of the agent and
  not behind the pointer, the last point of the first contiguous run becomes the sub-goal and the pointer
  moves to it; no point within 3 m → keep the previous sub-goal (or ``ref[progress]`` if none yet).
"""

from __future__ import annotations

from typing import Literal

import torch

from etp_rl.sim.base import Simulator

__all__ = ["Expert", "SubgoalTracker"]

INF = float("inf")


class SubgoalTracker:
    """RxR sub-goal pointer per agent over padded reference points ``ref`` [B,R,3] (``ref_len`` [B])."""

    def __init__(self, batch_size: int, max_ref: int, radius_m: float = 3.0) -> None:
        self.ref = torch.zeros(batch_size, max_ref, 3)
        self.ref_len = torch.ones(batch_size, dtype=torch.long)
        self.progress = torch.zeros(batch_size, dtype=torch.long)
        self.subgoal = torch.zeros(batch_size, 3)
        self.has_subgoal = torch.zeros(batch_size, dtype=torch.bool)
        self.radius_m = radius_m

    def reset(self, idx: torch.Tensor, ref: torch.Tensor, ref_len: torch.Tensor) -> None:
        r = min(ref.shape[1], self.ref.shape[1])
        self.ref[idx] = 0
        self.ref[idx, :r] = ref[:, :r]
        self.ref_len[idx] = ref_len.clamp(1, self.ref.shape[1])
        self.progress[idx] = 0
        self.has_subgoal[idx] = False

    def update(self, sim: Simulator, idx: torch.Tensor) -> torch.Tensor:
        """Advance the pointer of agents ``idx`` from their current positions; returns sub-goals [K,3]."""
        R = self.ref.shape[1]
        ar = torch.arange(R)
        ref = self.ref[idx]
        d = sim.geodesic_distance(idx, ref, sim.positions[idx])  # [K,R] (geodesic is symmetric)
        valid = (ar[None] < self.ref_len[idx, None]) & (ar[None] >= self.progress[idx, None])
        within = valid & (d <= self.radius_m)
        anyw = within.any(1)
        first = within.float().argmax(1)
        after_gap = (ar[None] > first[:, None]) & ~within
        gap_exists = after_gap.any(1)
        end = torch.where(gap_exists, after_gap.float().argmax(1) - 1, self.ref_len[idx] - 1)
        # points between first and the gap are all within by construction
        k = torch.arange(idx.numel())
        new_prog = torch.where(anyw, end, self.progress[idx])
        self.progress[idx] = new_prog
        prev = self.subgoal[idx]
        fallback = torch.where(self.has_subgoal[idx, None], prev, ref[k, self.progress[idx]])
        sg = torch.where(anyw[:, None], ref[k, end], fallback)
        self.subgoal[idx] = sg
        self.has_subgoal[idx] = True
        return sg


class Expert:
    """Expert action on the map (see module docstring).

    Args:
        mode: ``"r2r"`` (nearest-to-goal ghost) or ``"rxr"`` (nearest-to-sub-goal ghost).
        stop_radius_m: STOP when the agent is geodesically closer than this to the goal (1.5 m, reference).
        expert_cost: ``"goal_dist"`` (reference) or ``"path_plus_goal"``.
    """

    def __init__(self, mode: Literal["r2r", "rxr"] = "r2r", stop_radius_m: float = 1.5,
                 expert_cost: Literal["goal_dist", "path_plus_goal"] = "goal_dist") -> None:
        if mode not in ("r2r", "rxr"):
            raise ValueError(f"expert mode must be 'r2r' or 'rxr', got {mode!r}")
        if expert_cost not in ("goal_dist", "path_plus_goal"):
            raise ValueError(f"expert_cost must be 'goal_dist' or 'path_plus_goal', got {expert_cost!r}")
        self.mode, self.stop_radius_m, self.expert_cost = mode, stop_radius_m, expert_cost

    def __call__(self, sim: Simulator, idx: torch.Tensor, goal: torch.Tensor, ghost_real: torch.Tensor,
                 ghost_alive: torch.Tensor, ghost_path: torch.Tensor | None = None,
                 subgoal: torch.Tensor | None = None) -> torch.Tensor:
        """Expert choice for agents ``idx`` [K]: 0 = STOP, 1 + g = ghost slot g (the env adds the offset).

        Args:
            goal: [K,3]; ghost_real: [K,Ng,3]; ghost_alive: [K,Ng]; ghost_path: [K,Ng] graph distance from the
            current node to each ghost (for ``path_plus_goal``); subgoal: [K,3] (``rxr`` mode).
        """
        if self.mode == "r2r":  # one query for the agent and its ghosts (geodesics are per point)
            d = sim.geodesic_distance(idx, torch.cat([sim.positions[idx][:, None], ghost_real], 1), goal)
            d_agent, dg = d[:, 0], d[:, 1:]  # [K], [K,Ng]
        else:
            if subgoal is None:
                raise ValueError("Expert(mode='rxr') needs the sub-goal")
            d_agent = sim.geodesic_distance(idx, sim.positions[idx][:, None], goal)[:, 0]
            dg = sim.geodesic_distance(idx, ghost_real, subgoal)
        if self.expert_cost == "path_plus_goal":
            if ghost_path is None:
                raise ValueError("expert_cost='path_plus_goal' needs ghost_path")
            dg = dg + ghost_path
        dg = torch.where(ghost_alive, dg, INF)
        best = dg.argmin(1)
        stop = (d_agent < self.stop_radius_m) | ~ghost_alive.any(1)
        return torch.where(stop, 0, best + 1)
