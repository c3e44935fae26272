"""Several scans' graphs packed into flat torch tensors, so one gather serves B agents in different buildings.

Node indices are *local* to a scan (0..V_s-1). Per-scan all-pairs tables are flattened row-major and
concatenated: ``dist(s, i, j) = dist_flat[dist_off[s] + i * n_nodes[s] + j]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from etp_rl.data.mp3d_connectivity import ScanGraph, load_scan_graph
from etp_rl.sim.mp3d.nearest import nearest_nodes_into

__all__ = ["PackedGraphs", "scan_from_scene_id"]


def scan_from_scene_id(scene_id: str) -> str:
    """``mp3d/<scan>/<scan>.glb`` (any prefix) or a bare scan id -> scan id."""
    if scene_id.endswith(".glb"):
        return scene_id.rsplit("/", 1)[-1][: -len(".glb")]
    return scene_id


def _pad_lists(rows: list[np.ndarray], width: int) -> np.ndarray:
    out = np.full((len(rows), max(width, 1)), -1, dtype=np.int64)
    for r, v in enumerate(rows):
        out[r, : len(v)] = v
    return out


_GRID_M = 0.01  # exact-lookup grid
_BITS = 17  # per coordinate: ±655 m at 1 cm


def _position_keys(scan: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
    """int64 key of (scan, position rounded to the 1 cm grid); equal keys <=> same scan and grid cell."""
    q = torch.round(pos.double() / _GRID_M).long() + (1 << (_BITS - 1))
    q = q.clamp(0, (1 << _BITS) - 1)
    return (((scan.long() << _BITS | q[..., 0]) << _BITS | q[..., 1]) << _BITS) | q[..., 2]


@dataclass(eq=False)
class PackedGraphs:
    """Packed graphs of ``scans`` (S of them). Shapes: Ntot = sum of V_s, Vmax = max V_s, K = max degree.

    Attributes:
        scans: scan ids, [S]; ``scan_index`` maps them back.
        graphs: the ``ScanGraph`` objects (viewpoint ids, numpy tables).
        n_nodes, node_off: [S] long; global row of (s, i) = node_off[s] + i.
        floor, cam: [Ntot,3] float32 floor points / camera centres (Habitat frame).
        pos_pad: [S,Vmax,3] float32 floor points padded with +inf (for nearest-node queries).
        dist_flat, hops_flat: [sum V_s^2] float32 all-pairs distance (m) / hop count, inf if unreachable.
        dist_off: [S] long.
        nbr: [Ntot,K] long local neighbour indices, -1 padded (file order); nbr_len: [Ntot].
        nbr_len_m: [Ntot,K] float32 edge lengths (0 on padding).
        vis: [Ntot,Kv] long local indices of visible included viewpoints, -1 padded.
        key_sorted, key_node: sorted int64 keys of (scan, floor point on a 1 cm grid) and their local nodes, for
            the exact lookup of positions that *are* viewpoints (``exact_nodes``).
    """

    scans: list[str]
    scan_index: dict[str, int]
    graphs: list[ScanGraph]
    n_nodes: torch.Tensor
    node_off: torch.Tensor
    floor: torch.Tensor
    cam: torch.Tensor
    pos_pad: torch.Tensor
    dist_flat: torch.Tensor
    hops_flat: torch.Tensor
    dist_off: torch.Tensor
    nbr: torch.Tensor
    nbr_len: torch.Tensor
    nbr_len_m: torch.Tensor
    vis: torch.Tensor
    key_sorted: torch.Tensor
    key_node: torch.Tensor

    @classmethod
    def build(cls, scans: list[str], root: str | Path | None = None) -> PackedGraphs:
        """Load (cached) and pack the graphs of ``scans``; raises ``MissingDataError`` for a missing scan file."""
        if len(set(scans)) != len(scans):
            raise ValueError("duplicate scan ids in the scan list")
        graphs = [load_scan_graph(s, root) for s in scans]
        n = np.array([g.num_nodes for g in graphs], dtype=np.int64)
        node_off = np.concatenate([[0], np.cumsum(n)[:-1]])
        dist_off = np.concatenate([[0], np.cumsum(n**2)[:-1]])
        vmax = int(n.max())
        pos_pad = np.full((len(graphs), vmax, 3), np.inf, dtype=np.float32)
        nbr_rows, vis_rows, len_rows = [], [], []
        for s, g in enumerate(graphs):
            pos_pad[s, : g.num_nodes] = g.floor_pos
            for i in range(g.num_nodes):
                nb = np.flatnonzero(g.adj[i])
                nbr_rows.append(nb)
                len_rows.append(g.edge_len[i, nb])
                vis_rows.append(np.flatnonzero(g.visible[i]))
        kmax = max(len(r) for r in nbr_rows)
        nbr = _pad_lists(nbr_rows, kmax)
        nbr_len_m = np.zeros(nbr.shape, dtype=np.float32)
        for r, v in enumerate(len_rows):
            nbr_len_m[r, : len(v)] = v
        f32 = torch.float32
        floor = torch.as_tensor(np.concatenate([g.floor_pos for g in graphs]), dtype=f32)
        scan_of_row = torch.repeat_interleave(torch.arange(len(graphs)), torch.as_tensor(n))
        keys = _position_keys(scan_of_row, floor)
        key_sorted, order = keys.sort(stable=True)
        key_node = torch.arange(len(keys)) - torch.as_tensor(node_off)[scan_of_row]
        return cls(
            scans=list(scans),
            scan_index={s: i for i, s in enumerate(scans)},
            graphs=graphs,
            n_nodes=torch.as_tensor(n),
            node_off=torch.as_tensor(node_off),
            floor=floor,
            cam=torch.as_tensor(np.concatenate([g.cam_pos for g in graphs]), dtype=f32),
            pos_pad=torch.as_tensor(pos_pad),
            dist_flat=torch.as_tensor(np.concatenate([g.dist.ravel() for g in graphs]), dtype=f32),
            hops_flat=torch.as_tensor(np.concatenate([g.hops.ravel() for g in graphs]), dtype=f32),
            dist_off=torch.as_tensor(dist_off),
            nbr=torch.as_tensor(nbr),
            nbr_len=torch.as_tensor(np.array([len(r) for r in nbr_rows], dtype=np.int64)),
            nbr_len_m=torch.as_tensor(nbr_len_m),
            vis=torch.as_tensor(_pad_lists(vis_rows, max(len(r) for r in vis_rows))),
            key_sorted=key_sorted,
            key_node=key_node[order],
        )

    # ---- lookups (all vectorised; ``scan`` and node tensors broadcast together) ----
    def scan_ids(self, names: list[str]) -> torch.Tensor:
        """[B] scan indices of scene ids / scan names; KeyError naming any scan not in the packed set."""
        out = []
        for name in names:
            s = scan_from_scene_id(name)
            if s not in self.scan_index:
                raise KeyError(f"scan {s!r} (from scene id {name!r}) is not in this graph set of {len(self.scans)} "
                               f"scans; pass it in `scans=` (available: {', '.join(self.scans[:5])}, ...)")
            out.append(self.scan_index[s])
        return torch.as_tensor(out, dtype=torch.long)

    def rows(self, scan: torch.Tensor, node: torch.Tensor) -> torch.Tensor:
        """Global rows of local nodes ``node`` (any shape) in scans ``scan`` (broadcastable)."""
        return self.node_off[scan] + node

    def dist(self, scan: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        """Graph distance (m) between local nodes a and b of scan ``scan`` (broadcast); inf if unreachable."""
        return self.dist_flat[self.dist_off[scan] + a * self.n_nodes[scan] + b]

    def hops(self, scan: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        """Hop count between local nodes (broadcast); inf if unreachable."""
        return self.hops_flat[self.dist_off[scan] + a * self.n_nodes[scan] + b]

    def exact_nodes(self, scan: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
        """Local node of each point that is a viewpoint floor point (same 1 cm cell), else -1. Shapes broadcast:
        ``scan`` [K] or [K,P], ``points`` [K,P,3] -> [K,P]. O(log N) per point (sorted keys)."""
        sc = scan[:, None].expand(points.shape[:-1]) if scan.dim() == points.dim() - 2 else scan
        keys = _position_keys(sc, points)
        i = torch.searchsorted(self.key_sorted, keys).clamp(max=len(self.key_sorted) - 1)
        return torch.where(self.key_sorted[i] == keys, self.key_node[i], -1)

    def nearest_nodes(
        self, scan: torch.Tensor, points: torch.Tensor, floor_tol_m: float = 1.0
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Nearest viewpoint on the right floor for ``points`` [K,P,3] in scans ``scan`` [K].

        Among nodes whose floor point is within ``floor_tol_m`` vertically, take the horizontally nearest; if no
        node is on that floor, fall back to the least horizontal + vertical distance. Returns local nodes [K,P], horizontal error [K,P] (m)
        and vertical offset point.y - node.y [K,P] (m).
        """
        shape = points.shape[:-1]
        pts = np.ascontiguousarray(points.reshape(-1, 3).detach().numpy(), dtype=np.float32)
        sc = (scan[:, None].expand(shape) if scan.dim() == 1 and len(shape) == 2 else scan.expand(shape)).reshape(-1)
        node = torch.empty(pts.shape[0], dtype=torch.long)
        err = torch.empty(pts.shape[0])
        dyo = torch.empty(pts.shape[0])
        nearest_nodes_into(pts, np.ascontiguousarray(sc.numpy(), dtype=np.int64), self.floor.numpy(),
                           self.node_off.numpy(), self.n_nodes.numpy(), np.float32(floor_tol_m), node.numpy(),
                           err.numpy(), dyo.numpy())
        return node.view(shape), err.view(shape), dyo.view(shape)
