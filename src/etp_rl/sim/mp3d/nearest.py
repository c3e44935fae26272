"""Numba kernel of ``PackedGraphs.nearest_nodes``: the nearest viewpoint on the right floor, per point.

Why: the torch version was a dense search per building present (a dozen small ops per scan, a few hundred µs per
call), and ``TopoNavEnv`` calls it every step (the off-viewpoint points of the expert's and the metrics'
geodesics, the snapped starts of new episodes). The kernel gives the same answer bit for bit: the horizontal
distance is the float32 fma chain of torch's ``cdist`` (``donot_use_mm_for_euclid_dist``), the off-floor cost
``1e6 + dxz + |dy|`` is summed in float32 in the same order, and the first minimum wins. A point bit-equal to
the previous one of the same scan reuses its answer (dead ghost slots are runs of zeros).
``nearest_nodes_torch`` is that torch search, the readable reference; ``tests/sim/test_mp3d_graph.py`` checks
the two bit-equal.
"""

from __future__ import annotations

import numba
import numpy as np
import torch

from etp_rl._numba_fma import norm32

__all__ = ["nearest_nodes_into", "nearest_nodes_torch"]


def nearest_nodes_torch(floor: torch.Tensor, node_off: torch.Tensor, n_nodes: torch.Tensor, scan: torch.Tensor,
                        pts: torch.Tensor, floor_tol_m: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The kernel's answer in torch (one dense search per building): ``pts`` [P,3] in buildings ``scan`` [P];
    returns local node [P], horizontal error [P], vertical offset point.y - node.y [P]."""
    node, err, dyo = torch.empty(len(pts), dtype=torch.long), torch.empty(len(pts)), torch.empty(len(pts))
    for s in scan.unique().tolist():
        sel = (scan == s).nonzero().squeeze(1)
        p = pts[sel]
        off, n = int(node_off[s]), int(n_nodes[s])
        pos = floor[off : off + n]
        dxz = torch.cdist(p[:, [0, 2]], pos[:, [0, 2]], compute_mode="donot_use_mm_for_euclid_dist")
        dy = p[:, 1:2] - pos[None, :, 1]
        cost = torch.where(dy.abs() > floor_tol_m, 1e6 + dxz + dy.abs(), dxz)  # off the floor: last resort
        best = cost.argmin(1)
        r = torch.arange(len(sel))
        node[sel], err[sel], dyo[sel] = best, dxz[r, best], dy[r, best]
    return node, err, dyo


@numba.njit(cache=True, nogil=True)
def nearest_nodes_into(pts, scan, floor, node_off, n_nodes, floor_tol, node, err, dy_out):
    """``pts`` [P,3] f32 in buildings ``scan`` [P]; ``floor`` [Ntot,3] f32 packed viewpoint floor points with
    ``node_off`` / ``n_nodes`` [S]; ``floor_tol`` f32. Writes local ``node`` [P], horizontal ``err`` [P] and
    vertical offset point.y - node.y ``dy_out`` [P]."""
    big = np.float32(1e6)
    for p in range(pts.shape[0]):
        s = scan[p]
        px, py, pz = pts[p, 0], pts[p, 1], pts[p, 2]
        if p > 0 and scan[p - 1] == s and pts[p - 1, 0] == px and pts[p - 1, 1] == py and pts[p - 1, 2] == pz:
            node[p], err[p], dy_out[p] = node[p - 1], err[p - 1], dy_out[p - 1]
            continue
        off = node_off[s]
        best, bn, bd, by = np.float32(np.inf), 0, np.float32(0.0), np.float32(0.0)
        for j in range(n_nodes[s]):
            dxz = norm32(px - floor[off + j, 0], pz - floor[off + j, 2], np.float32(0.0))
            dy = py - floor[off + j, 1]
            ady = abs(dy)
            cost = np.float32(np.float32(big + dxz) + ady) if ady > floor_tol else dxz
            if cost < best:
                best, bn, bd, by = cost, j, dxz, dy
        node[p], err[p], dy_out[p] = bn, bd, by
