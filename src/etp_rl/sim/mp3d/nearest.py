"""Numba kernel of ``PackedGraphs.nearest_nodes``: the nearest viewpoint on the right floor, per point.

Why: the torch version was a dense search per building present (a dozen small ops per scan, a few hundred µs per
call), and ``TopoNavEnv`` calls it every step (the off-viewpoint points of the expert's and the metrics'
geodesics, the snapped starts of new episodes). The kernel gives the same answer bit for bit: the horizontal
distance is the float32 fma chain of torch's ``cdist`` (``donot_use_mm_for_euclid_dist``), the off-floor cost
``1e6 + dxz + |dy|`` is summed in float32 in the same order, and the first minimum wins. A point bit-equal to
the previous one of the same scan reuses its answer (dead ghost slots are runs of zeros).
``tests/sim/test_mp3d_graph.py`` compares it with the torch search.
"""

from __future__ import annotations

import numba
import numpy as np

from etp_rl._numba_fma import norm32

__all__ = ["nearest_nodes_into"]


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
