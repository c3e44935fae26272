"""Fused numba renderer of the house world: the same 12-view RGB-D panoramas as ``render.render_panorama``.

The eager-torch renderer makes a separate pass over all B x 12 x H x W pixels for every step of the column fill,
so it is bound by memory traffic (benchmarks/README.md §5). Here one ``@njit`` kernel does
the whole render per (agent, view): the slab test of its W column rays against the agent's boxes (walls = the
first ``n_wall_slots`` slots, the nearest hit; then the ``num_layers`` nearest partial boxes in front of it), the
per-column wall material, and the analytic per-row fill (wall span, floor texture or ceiling, then the partial
boxes far to near), written straight into the output arrays. Everything that is per row or per column of rays
(ray directions, row tangents, floor/ceiling depths, the ceiling colours, the pre-shaded tables) is computed by
the torch code's own helpers, and the per-pixel arithmetic is float32 in the torch code's order (with one fused
multiply-add where torch's CPU ``addcmul`` kernel fuses), so the images are bit-identical to the torch renderer's
(tests/sim/test_render_numba.py). On a CPU where torch dispatches a non-FMA ``addcmul`` kernel, pixels exactly
at a face, texture-row or floor-texel edge could differ.

Single-threaded (no ``parallel=True``: the machine's cores are shared) and ``nogil``; compiled once per machine
(``cache=True``).
"""

from __future__ import annotations

import time

import numba
import numpy as np
import torch

from etp_rl._numba_fma import fma32
from etp_rl.sim.house.catalog import WALL_HEIGHT_M
from etp_rl.sim.house.render import _NS, _SHADE_HI, _SHADE_LO, _rays, _shade_packed, _shaded_wall_table
from etp_rl.sim.house.scene import SceneBatch
from etp_rl.sim.house.textures import WALL_NA, WALL_NY, WALL_PERIOD_M

__all__ = ["render_panorama_numba"]

@numba.njit(cache=True, nogil=True, fastmath=False)
def _trunc(x):
    """float -> int64 toward zero (torch ``.long()``)."""
    return np.int64(x)


@numba.njit(cache=True, nogil=True, fastmath=False)
def _shade(c, shade, f255):
    """Packed colour ``c`` times ``shade``, channels clamped to [0, 255] and truncated (``render._shade_packed``)."""
    r = np.int32(min(max(np.float32((c >> 16) & 255) * shade, np.float32(0.0)), f255))
    g = np.int32(min(max(np.float32((c >> 8) & 255) * shade, np.float32(0.0)), f255))
    b = np.int32(min(max(np.float32(c & 255) * shade, np.float32(0.0)), f255))
    return (r << 16) | (g << 8) | b


@numba.njit(cache=True, nogil=True, fastmath=False)
def _slab(bx0, bz0, bx1, bz1, ox, oz, jx, jz):
    """Ray/box slab test of one column ray (inverse direction ``jx, jz``): entry, exit, x-face (``render._slab``)."""
    t1 = (bx0 - ox) * jx
    t2 = (bx1 - ox) * jx
    tminx, tmaxx = min(t1, t2), max(t1, t2)
    t3 = (bz0 - oz) * jz
    t4 = (bz1 - oz) * jz
    tminz, tmaxz = min(t3, t4), max(t3, t4)
    return max(tminx, tminz), min(tmaxx, tmaxz), tminx > tminz


@numba.njit(cache=True, nogil=True, fastmath=False)
def _render_kernel(boxes, valid, box_rgb, box_top, scene_row, room_grid, grid_origin, room_type, floor, floor_origin,
                   pos, dx, dz, ix, iz, yc, yck, inv_yc, sfc, sft, ceil_row, wall_tab,
                   nw, num_layers, num_views, grid_cell, floor_texel, floor_nx, floor_nz, grid_nx, grid_nz, num_types,
                   hc, hcky, depth_min, depth_max, out_rgb, out_depth):
    """Render K agents into ``out_rgb`` [K,V,3,H,W] uint8 and ``out_depth`` [K,V,1,H,W] float32.

    Per-column inputs [K, V*W] (``dx, dz`` ray directions with unit forward component, ``ix, iz`` their guarded
    inverses), per-row inputs [H] (``yc`` tangents, ``yck`` = yc * WALL_NY / WALL_HEIGHT, ``inv_yc``, ``sfc``
    floor/ceiling z-depth, ``sft`` = sfc / floor_texel), ``ceil_row`` [fl] packed ceiling colours of the rows
    looking up; ``room_grid`` and ``floor`` flattened over their distinct houses.
    """
    K, S = boxes.shape[0], boxes.shape[1]
    H = yc.shape[0]
    W = out_rgb.shape[4]
    fl = ceil_row.shape[0]
    L = num_layers
    n_floor = floor.shape[0]
    n_grid = room_grid.shape[0]
    n_wall = wall_tab.shape[0]
    inf = np.float32(np.inf)
    eps_out = np.float32(1e-4)
    s_min = np.float32(1e-3)
    zero, one = np.float32(0.0), np.float32(1.0)
    c01, c045 = np.float32(0.1), np.float32(0.045)
    period, n_a = np.float32(WALL_PERIOD_M), np.float32(WALL_NA)
    lvl_lo = np.float32(_SHADE_LO)
    lvl_scale = np.float32((_NS - 1) / (_SHADE_HI - _SHADE_LO))
    f255 = np.float32(255.0)
    # per-view column scratch [W] / [L, W]
    sw = np.empty(W, np.float32)
    wxf = np.empty(W, np.bool_)
    base = np.empty(W, np.int64)
    sfw = np.empty(W, np.float32)
    tin_a = np.empty(W, np.float32)
    tout_a = np.empty(W, np.float32)
    xf_a = np.empty(W, np.bool_)
    l_in = np.empty((max(L, 1), W), np.float32)
    l_out = np.empty((max(L, 1), W), np.float32)
    l_box = np.empty((max(L, 1), W), np.int64)
    l_xf = np.empty((max(L, 1), W), np.bool_)
    colour = np.empty((H, W), np.int32)
    depth = np.empty((H, W), np.float32)
    for k in range(K):
        ox, oz = pos[k, 0], pos[k, 2]
        u = scene_row[k]
        grow = u * (grid_nx * grid_nz)
        frow = u * (floor_nx * floor_nz)
        fox = (ox - floor_origin[k, 0]) / floor_texel
        foz = (oz - floor_origin[k, 1]) / floor_texel
        for v in range(num_views):
            r0 = v * W
            # ---- walls: nearest hit (column index 0's face orientation where nothing is hit, as torch's argmin)
            for w in range(W):
                sw[w] = inf
            for s in range(nw):
                if s > 0 and not valid[k, s]:
                    continue
                bx0, bz0, bx1, bz1 = boxes[k, s, 0], boxes[k, s, 2], boxes[k, s, 3], boxes[k, s, 5]
                vs = valid[k, s]
                for w in range(W):
                    tin, tout, xface = _slab(bx0, bz0, bx1, bz1, ox, oz, ix[k, r0 + w], iz[k, r0 + w])
                    if s == 0:
                        wxf[w] = xface
                    if vs and tout > tin and tout > eps_out and tin < sw[w]:
                        sw[w] = tin
                        wxf[w] = xface
            # ---- partial boxes: the L nearest in front of the wall, sorted near to far (ties: lower slot first)
            for j in range(L):
                for w in range(W):
                    l_in[j, w] = inf
                    l_out[j, w] = inf
                    l_box[j, w] = nw
                    l_xf[j, w] = False
            for s in range(nw, S if L > 0 else nw):
                if not valid[k, s]:
                    continue
                bx0, bz0, bx1, bz1 = boxes[k, s, 0], boxes[k, s, 2], boxes[k, s, 3], boxes[k, s, 5]
                for w in range(W):
                    tin, tout, xface = _slab(bx0, bz0, bx1, bz1, ox, oz, ix[k, r0 + w], iz[k, r0 + w])
                    tin_a[w] = max(tin, s_min) if (tout > tin and tout > eps_out and tin < sw[w]) else inf
                    tout_a[w] = tout
                    xf_a[w] = xface
                for w in range(W):
                    si = tin_a[w]
                    if si < l_in[L - 1, w]:
                        so, xs, bs = tout_a[w], xf_a[w], s
                        for j in range(L):
                            if si < l_in[j, w]:
                                l_in[j, w], si = si, l_in[j, w]
                                l_out[j, w], so = so, l_out[j, w]
                                l_xf[j, w], xs = xs, l_xf[j, w]
                                l_box[j, w], bs = bs, l_box[j, w]
            # ---- per-column wall material: room type of the side facing the camera, position along the wall, shade
            for w in range(W):
                s_w = sw[w]
                ddx, ddz = dx[k, r0 + w], dz[k, r0 + w]
                hx = ox + s_w * ddx
                hz = oz + s_w * ddz
                xf = wxf[w]
                if xf:
                    px = hx - c01 * np.sign(ddx)
                    pz = hz
                    a = hz
                else:
                    px = hx
                    pz = hz - c01 * np.sign(ddz)
                    a = hx
                gi = min(max(_trunc((px - grid_origin[k, 0]) / grid_cell), 0), grid_nx - 1)
                gj = min(max(_trunc((pz - grid_origin[k, 1]) / grid_cell), 0), grid_nz - 1)
                gidx = min(max(grow + gi * grid_nz + gj, 0), n_grid - 1)
                rt = room_type[k, room_grid[gidx]]
                q = a / period
                fr = abs(q - np.trunc(q))
                aidx = min(max(_trunc(fr * n_a), 0), WALL_NA - 1)
                wsh = (np.float32(0.8) if xf else one) / (one + c045 * s_w)
                lvl = min(max(_trunc(np.rint((wsh - lvl_lo) * lvl_scale)), 0), _NS - 1)
                base[w] = ((lvl * num_types + rt) * WALL_NA + aidx) * WALL_NY
                sfw[w] = s_w / floor_texel
            # ---- per-pixel background: wall span, else floor texture (rows >= fl) or ceiling
            for h in range(H):
                yk, sf_h, sft_h = yck[h], sfc[h], sft[h]
                for w in range(W):
                    s_w = sw[w]
                    yrow = fma32(yk, s_w, hcky)
                    if yrow >= zero and yrow < np.float32(WALL_NY):
                        t = min(max(_trunc(yrow), 0), WALL_NY - 1) + base[w]
                        colour[h, w] = wall_tab[min(max(t, 0), n_wall - 1)]
                        depth[h, w] = s_w
                    else:
                        depth[h, w] = sf_h
                        if h < fl:
                            colour[h, w] = ceil_row[h]
                        else:
                            sf = min(sft_h, sfw[w])
                            fi = _trunc(fma32(dx[k, r0 + w], sf, fox))
                            fj = _trunc(fma32(dz[k, r0 + w], sf, foz))
                            t = fi * floor_nz + fj + frow
                            colour[h, w] = floor[min(max(t, 0), n_floor - 1)]
            # ---- partial boxes, far to near
            for j in range(L - 1, -1, -1):
                for w in range(W):
                    si = l_in[j, w]
                    if not si < inf:
                        continue
                    so = l_out[j, w]
                    b = l_box[j, w]
                    y0, y1 = boxes[k, b, 1], boxes[k, b, 4]
                    shd = (np.float32(0.78) if l_xf[j, w] else np.float32(0.95)) / (one + c045 * si)
                    side = _shade(box_rgb[k, b], shd, f255)
                    shl = (np.float32(1.02) if y1 < hc else np.float32(0.6)) / (one + c045 * si)
                    lid_c = _shade(box_top[k, b], shl, f255)
                    for h in range(H):
                        y = yc[h]
                        yf = fma32(y, si, hc)
                        yb = fma32(y, so, hc)
                        if yf >= y0 and yf <= y1:
                            colour[h, w] = side
                            depth[h, w] = si
                        elif (yf > y1 and yb <= y1) or (yf < y0 and yb >= y0):
                            colour[h, w] = lid_c
                            depth[h, w] = ((y1 - hc) if y < zero else (y0 - hc)) * inv_yc[h]
            # ---- write out
            for h in range(H):
                for w in range(W):
                    c = colour[h, w]
                    out_rgb[k, v, 0, h, w] = (c >> 16) & 255
                    out_rgb[k, v, 1, h, w] = (c >> 8) & 255
                    out_rgb[k, v, 2, h, w] = c & 255
                    out_depth[k, v, 0, h, w] = min(max(depth[h, w], depth_min), depth_max)


def _np(t: torch.Tensor, dtype) -> np.ndarray:
    """A contiguous numpy view (a copy only where dtype or layout differ) of ``t``."""
    return np.ascontiguousarray(t.detach().numpy(), dtype=dtype)


def render_panorama_numba(scene: SceneBatch, pos: torch.Tensor, yaw: torch.Tensor, *, width: int = 64,
                          height: int | None = None, hfov_deg: float = 90.0, sensor_height_m: float = 1.25,
                          depth_min_m: float = 0.0, depth_max_m: float = 10.0, num_views: int = 12,
                          num_layers: int = 2, timings: dict[str, float] | None = None
                          ) -> tuple[torch.Tensor, torch.Tensor]:
    """Render the panoramas of K agents: RGB [K,V,3,H,W] uint8 and z-depth [K,V,1,H,W] float metres.

    Same signature and outputs as ``render.render_panorama`` (view v looks at heading ``yaw + v * 360/V deg``,
    counter-clockwise). ``timings`` (if given) accumulates seconds in ``"cast"`` (the per-ray and per-row set-up
    in torch) and ``"shade"`` (the fused kernel: slab test, material lookup and fill).
    """
    t0 = time.perf_counter()
    H = height or width
    K, V, W = pos.shape[0], num_views, width
    if K == 0:
        return torch.empty((0, V, 3, H, W), dtype=torch.uint8), torch.empty((0, V, 1, H, W), dtype=torch.float32)
    hc = float(sensor_height_m)
    dx, dz, f = _rays(yaw, width, hfov_deg, num_views)
    eps = 1e-9
    ix = 1.0 / torch.where(dx.abs() < eps, torch.full_like(dx, eps), dx)
    iz = 1.0 / torch.where(dz.abs() < eps, torch.full_like(dz, eps), dz)
    yc = (H / 2 - (torch.arange(H, dtype=torch.float32) + 0.5)) / f  # [H] row tangents (up positive)
    inv_yc = 1.0 / yc
    sfc = torch.where(yc < 0, -hc * inv_yc, (WALL_HEIGHT_M - hc) * inv_yc)  # floor / ceiling z-depth per row
    fl = int((yc >= 0).sum())
    ceil_row = _shade_packed(torch.full((fl,), (236 << 16) | (236 << 8) | 232, dtype=torch.int32),
                             0.97 / (1.0 + 0.045 * sfc[:fl]))
    ky = WALL_NY / WALL_HEIGHT_M
    yck = yc * ky
    hcky = torch.full((1,), hc * ky)  # float32, as the torch fill's addcmul operand
    sft = sfc / scene.floor_texel
    wall_tab = _shaded_wall_table()
    num_types = int(wall_tab.numel() // (_NS * WALL_NA * WALL_NY))
    nw = int(scene.n_wall_slots)
    L = max(0, min(num_layers, scene.boxes.shape[1] - nw))
    f32, i32, i64 = np.float32, np.int32, np.int64
    rgb = np.empty((K, V, 3, H, W), np.uint8)
    depth = np.empty((K, V, 1, H, W), np.float32)
    t1 = time.perf_counter()
    _render_kernel(
        _np(scene.boxes, f32), _np(scene.box_valid, np.bool_), _np(scene.rgb, i32), _np(scene.top, i32),
        _np(scene.scene_row, i64), _np(scene.room_grid, i64).reshape(-1), _np(scene.grid_origin, f32),
        _np(scene.room_type, i64), _np(scene.floor, i32).reshape(-1), _np(scene.floor_origin, f32),
        _np(pos, f32), _np(dx, f32), _np(dz, f32), _np(ix, f32), _np(iz, f32), _np(yc, f32), _np(yck, f32),
        _np(inv_yc, f32), _np(sfc, f32), _np(sft, f32), _np(ceil_row, i32), _np(wall_tab, i32),
        nw, L, V, f32(scene.grid_cell), f32(scene.floor_texel), scene.floor.shape[1], scene.floor.shape[2],
        scene.room_grid.shape[1], scene.room_grid.shape[2], num_types, f32(hc), f32(hcky.item()),
        f32(depth_min_m), f32(depth_max_m), rgb, depth)
    t2 = time.perf_counter()
    if timings is not None:
        timings["cast"] = timings.get("cast", 0.0) + t1 - t0
        timings["shade"] = timings.get("shade", 0.0) + t2 - t1
    return torch.from_numpy(rgb), torch.from_numpy(depth)
