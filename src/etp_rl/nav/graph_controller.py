"""Controller for ``MP3DGraphSim``: executes high-level moves by walking edges between viewpoints.

A :class:`etp_rl.nav.controller.Controller` like ``LowLevelController`` (``single_step_control``, ``teleport``;
``go_to`` is the base class's), so ``TopoNavEnv`` runs unchanged on the graph world. A move to a target position goes to the
viewpoint it stands for: the nearest neighbour of the current viewpoint (or the current one), falling back to
the nearest viewpoint of the building when no neighbour is within ``snap_m``. The agent turns to face the
direction of travel (as rotate-then-forward would), and the straight segment is recorded every ``record_step_m``
(0.25 m, the continuous FORWARD step) so that path-shape metrics (nDTW against the dense R2R-CE GT locations)
see a path sampled like a continuous agent's, not one point per 2 m edge.
"""

from __future__ import annotations

import math

import torch

from etp_rl.nav.controller import Controller, PathRecorder
from etp_rl.sim.mp3d.graph_sim import MP3DGraphSim, yaw_to_target

__all__ = ["GraphController"]


class GraphController(Controller):
    """Batched edge-walking controller on an :class:`MP3DGraphSim`.

    Args:
        sim: the graph simulator.
        recorder: receives the densified positions.

    Keyword Args:
        record_step_m: spacing of the recorded points along an edge.
        snap_m: max distance from a target to the neighbour it is taken to mean.
        tryout: accepted for interface parity; nothing collides on a graph.
    """

    def __init__(self, sim: MP3DGraphSim, recorder: PathRecorder, *, record_step_m: float = 0.25,
                 snap_m: float = 1.5, tryout: bool = False) -> None:
        if not isinstance(sim, MP3DGraphSim):
            raise TypeError(f"GraphController needs an MP3DGraphSim, got {type(sim).__name__}")
        self.sim, self.recorder = sim, recorder
        self.record_step_m, self.snap_m = record_step_m, snap_m
        self.num_low_level_steps = 0  # edges walked

    def _target_nodes(self, idx: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        pk, sim = self.sim.packed, self.sim
        scan, node = sim.scan_idx[idx], sim.nodes[idx]
        nb = torch.cat([node[:, None], pk.nbr[pk.rows(scan, node)]], 1)  # [K,1+Kmax], the current node first
        pos = pk.floor[pk.rows(scan[:, None], nb.clamp(min=0))]
        d = (pos - target[:, None]).norm(dim=-1).masked_fill(nb < 0, float("inf"))
        best_d, best = d.min(1)
        out = nb.gather(1, best[:, None]).squeeze(1)
        far = best_d > self.snap_m
        if bool(far.any()):
            out[far] = sim.snap(idx[far], target[far][:, None])[0][:, 0]
        return out

    def _walk(self, idx: torch.Tensor, nodes: torch.Tensor, yaw: torch.Tensor | None) -> None:
        """Move agents to ``nodes`` recording the straight segment densely; yaw = travel direction if None."""
        a = self.sim.positions[idx]
        moved = nodes != self.sim.nodes[idx]
        b = self.sim.packed.floor[self.sim.packed.rows(self.sim.scan_idx[idx], nodes)]
        if yaw is None:
            yaw = torch.where(moved, yaw_to_target(b - a), self.sim.yaws[idx])
        self.sim.move_to(idx, nodes, yaw)
        self.num_low_level_steps += int(moved.sum())
        seg = (b - a).norm(dim=-1)
        n = torch.ceil(seg / self.record_step_m).long().clamp(min=1)  # points per segment, end included
        self.recorder.record_segments(idx, a, b, n)

    def single_step_control(self, idx: torch.Tensor, target: torch.Tensor,
                            generator: torch.Generator | None = None) -> None:
        """Walk agents ``idx`` [K] to the viewpoints meant by ``target`` [K,3], facing the travel direction."""
        if idx.numel():
            self._walk(idx, self._target_nodes(idx, target), None)

    def teleport(self, idx: torch.Tensor, pos: torch.Tensor, yaw: torch.Tensor) -> None:
        """Teleport to the viewpoints at ``pos`` (training's ``back_algo=teleport``), one straight segment."""
        if not idx.numel():
            return
        nodes = self.sim.snap(idx, pos[:, None])[0][:, 0]
        self.sim.move_to(idx, nodes, torch.remainder(yaw, 2 * math.pi))
        self.recorder.record(idx, self.sim.positions[idx])
