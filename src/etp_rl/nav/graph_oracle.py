"""Graph-oracle waypoint predictor for ``MP3DGraphSim``: the true navigable neighbours are the candidates.

This is what ETP-R1's discrete pretraining sees (every unvisited neighbour is a candidate), used here online.
For augmentation, candidate positions can be jittered (``noise_m``, horizontal Gaussian, the polar angle and
distance follow the jittered position) and candidates can be dropped (``dropout``; an agent always keeps at
least one candidate if it has a neighbour). ``Candidates.positions`` carries the (possibly jittered) world
positions, and ``nodes`` gives the true viewpoint behind each candidate, so the env can snap back to it.
"""

from __future__ import annotations

import math

import torch

from etp_rl.nav.waypoints.base import Candidates
from etp_rl.perception.base import PanoramaViews
from etp_rl.sim.base import Simulator
from etp_rl.sim.mp3d.graph_sim import MP3DGraphSim, yaw_to_target

__all__ = ["GraphCandidates", "GraphOracleWaypoints"]

SECTOR = 2 * math.pi / 12


class GraphCandidates(Candidates):
    """:class:`Candidates` plus ``nodes`` [K,C]: the local viewpoint index behind each candidate (-1 pad)."""

    def __init__(self, *, nodes: torch.Tensor, **kw: torch.Tensor) -> None:
        super().__init__(**kw)
        self.nodes = nodes


class GraphOracleWaypoints:
    """True neighbours as waypoint candidates (docs/architecture.md §4.2), optionally noisy / thinned for training.

    Keyword Args:
        max_candidates: slots C; when an agent has more neighbours, the nearest C are kept. None = the largest
            degree in the loaded graphs (13 on MP3D), so no neighbour is ever lost.
        noise_m: std of the horizontal Gaussian jitter of candidate positions when ``augment`` is True.
        dropout: probability of dropping each candidate when ``augment`` is True.
    """

    needs_views = False

    def __init__(self, *, max_candidates: int | None = None, noise_m: float = 0.0, dropout: float = 0.0) -> None:
        if not 0.0 <= dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {dropout}")
        if noise_m < 0:
            raise ValueError(f"noise_m must be >= 0, got {noise_m}")
        self.max_candidates = max_candidates
        self.noise_m = float(noise_m)
        self.dropout = float(dropout)

    def __call__(
        self,
        sim: Simulator,
        idx: torch.Tensor,
        views: PanoramaViews | None = None,
        *,
        augment: bool = False,
        generator: torch.Generator | None = None,
    ) -> GraphCandidates:
        if not isinstance(sim, MP3DGraphSim):
            raise TypeError(f"GraphOracleWaypoints needs an MP3DGraphSim, got {type(sim).__name__}")
        pk = sim.packed
        idx = torch.as_tensor(idx, dtype=torch.long)
        scan, node, yaw = sim.scan_idx[idx], sim.nodes[idx], sim.yaws[idx]
        rows = pk.rows(scan, node)
        nb = pk.nbr[rows]  # [K,Kmax]
        mask = nb >= 0
        here = pk.floor[rows]
        pos = pk.floor[pk.rows(scan[:, None], nb.clamp(min=0))]  # [K,Kmax,3]
        if augment and self.noise_m > 0:
            jit = torch.randn(pos.shape, generator=generator) * self.noise_m
            jit[..., 1] = 0
            pos = pos + jit
        d = pos - here[:, None]
        dist = torch.hypot(d[..., 0], d[..., 2])
        if augment and self.dropout > 0:
            drop = (torch.rand(mask.shape, generator=generator) < self.dropout) & mask
            all_gone = mask.any(1) & ~(mask & ~drop).any(1)
            keep_one = torch.zeros_like(mask)
            keep_one[all_gone, torch.where(mask, dist, float("inf"))[all_gone].argmin(1)] = True
            mask = mask & (~drop | keep_one)
        # order: real candidates first, nearest first; cut to C slots
        order = torch.where(mask, dist, float("inf")).argsort(dim=1, stable=True)
        c = self.max_candidates or int(pk.nbr.shape[1])
        order = order[:, :c]
        take = lambda t: t.gather(1, order)
        mask, dist, nb = take(mask), take(dist), take(nb)
        pos = pos.gather(1, order[..., None].expand(-1, -1, 3))
        angle = torch.remainder(yaw_to_target(pos - here[:, None]) - yaw[:, None], 2 * math.pi)  # CCW relative
        view = torch.remainder(torch.round(angle / SECTOR).long(), 12)
        z = lambda t: torch.where(mask, t, torch.zeros_like(t))
        return GraphCandidates(
            angle_cc=z(angle), distance=z(dist), view=z(view), mask=mask,
            positions=torch.where(mask[..., None], pos, here[:, None].expand_as(pos)), nodes=torch.where(mask, nb, -1),
        )
