"""``MP3DGraphSim``: B agents standing on real Matterport3D viewpoints, moving along navigable edges (docs/architecture.md §3.2).

What the ``Simulator`` contract means on a graph:

* **Positions** are viewpoint floor points (Habitat frame). ``reset``/``teleport`` snap any given position to the
  nearest included viewpoint on the right floor and raise if it is farther than ``snap_tolerance_m``; the
  node-level ``reset_nodes``/``move_to`` take viewpoint indices directly (what the env uses).
* **Yaw** is kept when moving along an edge ("heading kept"); only turns and teleports change it.
* **Low-level actions** (``step``): TURN_LEFT / TURN_RIGHT add / subtract ``settings.turn_angle_deg`` to the yaw;
  MOVE_FORWARD moves one whole *edge* to the neighbour whose direction is best aligned with the heading, if it is
  within ``forward_cone_deg`` of it (otherwise the agent stays and ``collided`` is True). STOP does nothing.
  A graph has no 0.25 m steps: the high-level env teleports to chosen viewpoints instead (as ETP-R1 training
  does), so ``step`` exists for contract completeness and for scripted tests.
* **Geodesic distance** is the shortest path on the graph with 3-D camera-centre edge lengths (metres). For a
  point that is not a viewpoint, the straight-line offset to its snapped viewpoint is added (exact on viewpoints).
* **No images**: ``panorama`` raises; use ``etp_rl.perception.graph_features`` (blind geometric features or an
  HDF5 feature file).
"""

from __future__ import annotations

import math
from pathlib import Path

import torch

from etp_rl.data.mp3d_connectivity import ScanGraph, list_scans
from etp_rl.sim.base import MOVE_FORWARD, TURN_LEFT, TURN_RIGHT, SimSettings, Simulator, partial_reset_args
from etp_rl.sim.mp3d.packed import PackedGraphs

__all__ = ["MP3DGraphSim", "heading_to_yaw", "yaw_to_target"]

TWO_PI = 2 * math.pi


def heading_to_yaw(heading: torch.Tensor | float) -> torch.Tensor:
    """R2R heading (clockwise from +y in MP3D) -> Habitat yaw ψ = (2π − h) mod 2π (docs/conventions.md §0)."""
    return torch.remainder(TWO_PI - torch.as_tensor(heading, dtype=torch.float32), TWO_PI)


def yaw_to_target(delta: torch.Tensor) -> torch.Tensor:
    """Habitat yaw facing displacement ``delta`` [...,3]: ψ = atan2(−dx, −dz) (docs/conventions.md §0)."""
    return torch.atan2(-delta[..., 0], -delta[..., 2])


def _wrap(a: torch.Tensor) -> torch.Tensor:
    """Angle to (−π, π]."""
    return torch.remainder(a + math.pi, TWO_PI) - math.pi


class MP3DGraphSim(Simulator):
    """Batched graph world over the real MP3D navigation graphs.

    Args:
        batch_size: B agents.

    Keyword Args:
        scans: scan ids to load (default: all 90 of ``scans.txt``); an agent can only be placed in these.
        root: data root (default ``etp_rl.paths.data_root()``).
        settings: ``SimSettings`` (default R2R-CE; only ``turn_angle_deg`` matters on a graph).
        forward_cone_deg: half-angle of the cone in which MOVE_FORWARD looks for a neighbour.
        snap_tolerance_m: max horizontal distance from a given position to its viewpoint in ``reset``/``teleport``.
        floor_tol_m: vertical tolerance for "on the same floor" when snapping.

    Examples:
        >>> sim = MP3DGraphSim(2, scans=["17DRP5sb8fy"])  # doctest: +SKIP
        >>> sim.reset_nodes(["17DRP5sb8fy"] * 2, torch.tensor([0, 1]), torch.zeros(2))  # doctest: +SKIP
    """

    def __init__(
        self,
        batch_size: int,
        *,
        scans: list[str] | None = None,
        root: str | Path | None = None,
        settings: SimSettings | None = None,
        forward_cone_deg: float = 15.0,
        snap_tolerance_m: float = 2.0,
        floor_tol_m: float = 1.0,
    ) -> None:
        self.batch_size = int(batch_size)
        self.settings = settings if settings is not None else SimSettings()
        self.forward_cone = math.radians(forward_cone_deg)
        self.snap_tolerance_m = float(snap_tolerance_m)
        self.floor_tol_m = float(floor_tol_m)
        self.packed = PackedGraphs.build(list(scans) if scans is not None else list_scans(root), root)
        B = self.batch_size
        self._scan = torch.zeros(B, dtype=torch.long)
        self._node = torch.zeros(B, dtype=torch.long)
        self._yaw = torch.zeros(B, dtype=torch.float32)
        self._placed = False

    # ---------------------------------------------------------------- state
    @property
    def scans(self) -> list[str]:
        return self.packed.scans

    @property
    def scan_idx(self) -> torch.Tensor:
        """[B] index into ``scans`` of each agent's building."""
        return self._scan.clone()

    @property
    def nodes(self) -> torch.Tensor:
        """[B] local viewpoint index of each agent."""
        return self._node.clone()

    @property
    def positions(self) -> torch.Tensor:
        return self.packed.floor[self.packed.rows(self._scan, self._node)]

    @property
    def yaws(self) -> torch.Tensor:
        return self._yaw.clone()

    def graph(self, b: int) -> ScanGraph:
        """The ``ScanGraph`` agent ``b`` is in."""
        return self.packed.graphs[int(self._scan[b])]

    def viewpoint_ids(self) -> list[str]:
        """[B] viewpoint id of each agent."""
        return [self.packed.graphs[s].ids[n] for s, n in zip(self._scan.tolist(), self._node.tolist())]

    # ---------------------------------------------------------------- placement
    def reset_nodes(self, scene_ids: list[str], nodes: torch.Tensor, yaws: torch.Tensor) -> None:
        """Place all B agents on local viewpoints ``nodes`` [B] of ``scene_ids`` [B] with ``yaws`` [B]."""
        if len(scene_ids) != self.batch_size:
            raise ValueError(f"reset_nodes: {len(scene_ids)} scene ids for batch size {self.batch_size}")
        scan = self.packed.scan_ids(scene_ids)
        nodes = torch.as_tensor(nodes, dtype=torch.long).reshape(self.batch_size)
        self._check_nodes(scan, nodes)
        self._scan, self._node = scan, nodes.clone()
        self._yaw = torch.remainder(torch.as_tensor(yaws, dtype=torch.float32).reshape(-1).clone(), TWO_PI)
        self._placed = True

    def reset_viewpoints(self, scene_ids: list[str], viewpoints: list[str], yaws: torch.Tensor) -> None:
        """Place all B agents on viewpoint ids (KeyError naming the scan and id if one is unknown)."""
        scan = self.packed.scan_ids(scene_ids)
        nodes = [self.packed.graphs[s].node(v) for s, v in zip(scan.tolist(), viewpoints)]
        self.reset_nodes(scene_ids, torch.as_tensor(nodes), yaws)

    def reset(self, scene_ids: list[str], positions: torch.Tensor, yaws: torch.Tensor) -> None:
        """Place agents at the viewpoints nearest ``positions`` [B,3] (snapped; error beyond the tolerance)."""
        scan = self.packed.scan_ids(scene_ids)
        nodes = self._snap_checked(scan, torch.as_tensor(positions, dtype=torch.float32).reshape(-1, 3), scene_ids)
        self.reset_nodes(scene_ids, nodes, yaws)

    def reset_agents(self, idx: torch.Tensor, scene_ids: list[str], positions: torch.Tensor,
                     yaws: torch.Tensor) -> None:
        """Partial reset: place agents ``idx`` [K] in ``scene_ids`` [K] at the viewpoints nearest ``positions``
        [K,3] (snapped and checked as in ``reset``), yaws [K]; the other agents keep their building and pose."""
        self._require_placed()
        idx, scene_ids, positions, yaws = partial_reset_args(self.batch_size, idx, scene_ids, positions, yaws)
        scan = self.packed.scan_ids(scene_ids)
        nodes = self._snap_checked(scan, positions, scene_ids)
        self._scan[idx] = scan
        self._node[idx] = nodes
        self._yaw[idx] = torch.remainder(yaws, TWO_PI)

    def move_to(self, idx: torch.Tensor, nodes: torch.Tensor, yaws: torch.Tensor | None = None) -> None:
        """Teleport agents ``idx`` [K] to local viewpoints ``nodes`` [K] of their building; yaw kept if None."""
        self._require_placed()
        idx = torch.as_tensor(idx, dtype=torch.long)
        nodes = torch.as_tensor(nodes, dtype=torch.long)
        self._check_nodes(self._scan[idx], nodes)
        self._node[idx] = nodes
        if yaws is not None:
            self._yaw[idx] = torch.remainder(torch.as_tensor(yaws, dtype=torch.float32), TWO_PI)

    def teleport(self, idx: torch.Tensor, positions: torch.Tensor, yaws: torch.Tensor) -> None:
        self._require_placed()
        idx = torch.as_tensor(idx, dtype=torch.long)
        names = [self.packed.scans[s] for s in self._scan[idx].tolist()]
        nodes = self._snap_checked(self._scan[idx], torch.as_tensor(positions, dtype=torch.float32), names)
        self.move_to(idx, nodes, yaws)

    # ---------------------------------------------------------------- motion
    def neighbours(self, idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Navigable neighbours of agents ``idx`` [K]: local nodes [K,Kmax] (-1 pad) and their mask [K,Kmax]."""
        rows = self.packed.rows(self._scan[idx], self._node[idx])
        nb = self.packed.nbr[rows]
        return nb, nb >= 0

    def step(self, idx: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Low-level actions on the graph (see module docstring); returns ``collided`` [K] bool."""
        self._require_placed()
        idx = torch.as_tensor(idx, dtype=torch.long)
        actions = torch.as_tensor(actions, dtype=torch.long)
        turn = math.radians(self.settings.turn_angle_deg)
        dyaw = (actions == TURN_LEFT).float() * turn - (actions == TURN_RIGHT).float() * turn
        self._yaw[idx] = torch.remainder(self._yaw[idx] + dyaw, TWO_PI)
        collided = torch.zeros(idx.shape[0], dtype=torch.bool)
        fwd = actions == MOVE_FORWARD
        if fwd.any():
            fi = idx[fwd]
            scan = self._scan[fi]
            nb, mask = self.neighbours(fi)  # [F,K]
            here = self.packed.floor[self.packed.rows(scan, self._node[fi])]  # [F,3]
            there = self.packed.floor[self.packed.rows(scan[:, None], nb.clamp(min=0))]  # [F,K,3]
            off = _wrap(yaw_to_target(there - here[:, None]) - self._yaw[fi, None]).abs()
            off = off.masked_fill(~mask, float("inf"))
            best_off, best = off.min(-1)
            ok = best_off <= self.forward_cone
            self._node[fi[ok]] = nb.gather(1, best[:, None]).squeeze(1)[ok]
            collided[fwd] = ~ok
        return collided

    def panorama(self, idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        raise NotImplementedError(
            "MP3DGraphSim has no images (no Matterport3D meshes or skyboxes here). Use "
            "etp_rl.perception.graph_features.BlindGraphFeaturizer for geometric view features, or "
            "HDF5ViewFeatures for a user-supplied feature file (key '{scan}_{viewpoint}' -> [36 or 12, D])."
        )

    # ---------------------------------------------------------------- geometry
    def snap(self, idx: torch.Tensor, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Nearest viewpoints on the right floor for ``points`` [K,P,3] in agents' buildings.

        Returns local nodes [K,P], horizontal error [K,P] and vertical offset [K,P] (metres)."""
        idx = torch.as_tensor(idx, dtype=torch.long)
        return self.packed.nearest_nodes(self._scan[idx], points, self.floor_tol_m)

    def node_distance(self, idx: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        """Graph distance (m) between local nodes a [K,P] and b [K] (or [K,P]) in agents ``idx``'s buildings."""
        idx = torch.as_tensor(idx, dtype=torch.long)
        scan = self._scan[idx]
        b = b[:, None] if b.dim() == 1 and a.dim() == 2 else b
        return self.packed.dist(scan[:, None] if a.dim() == 2 else scan, a, b)

    def geodesic_distance(self, idx: torch.Tensor, points: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        self._require_placed()
        idx = torch.as_tensor(idx, dtype=torch.long)
        points = torch.as_tensor(points, dtype=torch.float32)
        goal = torch.as_tensor(goal, dtype=torch.float32)
        scan = self._scan[idx]
        pn = self._nodes_of(scan, points)  # [K,P]
        gn = self._nodes_of(scan, goal[:, None])  # [K,1]
        p_off = (points - self.packed.floor[self.packed.rows(scan[:, None], pn)]).norm(dim=-1)
        g_off = (goal - self.packed.floor[self.packed.rows(scan, gn[:, 0])]).norm(dim=-1)
        return self.packed.dist(scan[:, None], pn, gn) + p_off + g_off[:, None]

    def _nodes_of(self, scan: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
        """[K,P] viewpoints of ``points`` [K,P,3]: exact lookup first (the common case: positions handed out by
        this sim), nearest-on-floor search (one kernel call) only for the points that are not viewpoints."""
        pk = self.packed
        node = pk.exact_nodes(scan, points)
        miss = node < 0
        if bool(miss.any()):
            sc = scan[:, None].expand(miss.shape)[miss]
            node[miss] = pk.nearest_nodes(sc, points[miss][:, None], self.floor_tol_m)[0][:, 0]
        return node

    def shortest_path(self, idx: int, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        self._require_placed()
        s = int(self._scan[idx])
        i = torch.as_tensor([idx])
        ab = torch.stack([torch.as_tensor(a, dtype=torch.float32), torch.as_tensor(b, dtype=torch.float32)])
        na, nb = self.packed.nearest_nodes(self._scan[i], ab[None], self.floor_tol_m)[0][0].tolist()
        path = self.packed.graphs[s].path(na, nb)
        if not path:
            return torch.zeros(0, 3)
        return self.packed.floor[self.packed.node_off[s] + torch.as_tensor(path)]

    # ---------------------------------------------------------------- checks
    def _require_placed(self) -> None:
        if not self._placed:
            raise RuntimeError("MP3DGraphSim: call reset()/reset_nodes() before moving or querying agents")

    def _check_nodes(self, scan: torch.Tensor, nodes: torch.Tensor) -> None:
        bad = (nodes < 0) | (nodes >= self.packed.n_nodes[scan])
        if bad.any():
            k = int(bad.nonzero()[0, 0])
            s = self.packed.scans[int(scan[k])]
            raise IndexError(f"node {int(nodes[k])} out of range for scan {s!r} "
                             f"({int(self.packed.n_nodes[scan[k]])} included viewpoints)")

    def _snap_checked(self, scan: torch.Tensor, positions: torch.Tensor, names: list[str]) -> torch.Tensor:
        node, err, dy = self.packed.nearest_nodes(scan, positions[:, None], self.floor_tol_m)
        node, err, dy = node[:, 0], err[:, 0], dy[:, 0]
        bad = (err > self.snap_tolerance_m) | (dy.abs() > self.floor_tol_m)
        if bad.any():
            k = int(bad.nonzero()[0, 0])
            raise ValueError(f"position {positions[k].tolist()} in scan {names[k]!r} is {float(err[k]):.2f} m "
                             f"(horizontal) / {float(dy[k]):.2f} m (vertical) from the nearest viewpoint; tolerance "
                             f"{self.snap_tolerance_m} m / {self.floor_tol_m} m")
        return node
