"""Batched, vectorised 12-view RGB-D panorama renderer for the 2.5-D house world.

Walls and objects are vertical extrusions (axis-aligned boxes), so one ray per image column is enough: each
column ray is cast against the boxes of its agent's house (slab test, vectorised over agents x 12 views x W
columns x boxes), giving the nearest full-height wall and the ``num_layers`` nearest partial boxes in front of
it (furniture, lintels, rugs). Each column is then filled analytically: a point at z-depth ``s`` on the
column's ray at image row v sits at height ``h_cam + y_v s`` (``y_v`` the row's tangent), so a box face
``[y0, y1]`` covers the rows with ``y0 <= h_cam + y_v s <= y1``, its top the rows between the heights at entry
and exit, and the floor/ceiling the rows beyond the wall. Rays are parametrised by z-depth (unit forward
component), so the depth image is z-depth directly.

Colours come from baked, pre-shaded textures (``textures``): walls by the room type of the side they face,
floors per house, objects by their own colour (tops by their top colour), with face and distance shading.
Speed: the work is done in chunks of a few agents so the per-pixel intermediates stay in cache, colours are
packed int32 written once, and only columns that see a partial box pay for it.
"""

from __future__ import annotations

import math
import time

import torch

from etp_rl.sim.house.catalog import WALL_HEIGHT_M
from etp_rl.sim.house.scene import SceneBatch
from etp_rl.sim.house.textures import WALL_NA, WALL_NY, WALL_PERIOD_M, wall_table

__all__ = ["ColumnHits", "cast_columns", "render_panorama", "visible_objects"]

_INF = float("inf")
_NS = 16  # shade levels of the pre-shaded wall table
_SHADE_LO, _SHADE_HI = 0.35, 1.05
_CHUNK_PIXELS = 1 << 18
_TABLES: dict[str, torch.Tensor] = {}


def _shaded_wall_table() -> torch.Tensor:
    """[NS * T * NA * NY] packed wall colours at ``_NS`` shade levels."""
    if "wall" not in _TABLES:
        t = wall_table()
        rgb = torch.stack([(t >> 16) & 255, (t >> 8) & 255, t & 255], -1).float()
        lv = torch.linspace(_SHADE_LO, _SHADE_HI, _NS)[:, None, None]
        c = (rgb[None] * lv).round().clamp(0, 255).int()
        _TABLES["wall"] = ((c[..., 0] << 16) | (c[..., 1] << 8) | c[..., 2]).reshape(-1)
    return _TABLES["wall"]


def _shade_packed(c: torch.Tensor, shade: torch.Tensor) -> torch.Tensor:
    """Packed colours ``c`` times ``shade`` (same shape), re-packed."""
    r = (((c >> 16) & 255).float() * shade).clamp_(0, 255).int()
    g = (((c >> 8) & 255).float() * shade).clamp_(0, 255).int()
    b = ((c & 255).float() * shade).clamp_(0, 255).int()
    return (r << 16) | (g << 8) | b


class ColumnHits:
    """Per-column ray hits, R = views x columns: dx, dz [K,R]; s_wall, wall_xface [K,R]; layer_s_in/out,
    layer_box, layer_xface [K,R,L] (s_in inf = no layer; box indices into the scene's box slots)."""

    def __init__(self, **kw) -> None:
        self.__dict__.update(kw)


def _rays(yaw: torch.Tensor, width: int, hfov_deg: float, num_views: int) -> tuple[torch.Tensor, torch.Tensor, float]:
    f = (width / 2) / math.tan(math.radians(hfov_deg) / 2)
    xc = (torch.arange(width, dtype=torch.float32) + 0.5 - width / 2) / f
    psi = yaw[:, None].float() + torch.arange(num_views, dtype=torch.float32) * (2 * math.pi / num_views)
    s, c = torch.sin(psi)[..., None], torch.cos(psi)[..., None]
    # forward (-sin, -cos), right (cos, -sin): a direction with unit forward component
    dx = (-s + xc * c).reshape(yaw.shape[0], -1)
    dz = (-c - xc * s).reshape(yaw.shape[0], -1)
    return dx, dz, f


def _slab(b: torch.Tensor, ox: torch.Tensor, oz: torch.Tensor, ix: torch.Tensor, iz: torch.Tensor):
    """Ray/box slab test: boxes b [K,S,6], origins [K,1], inverse directions [K,R,1] -> tin, tout, xface [K,R,S]."""
    t1 = (b[..., 0] - ox)[:, None] * ix
    t2 = (b[..., 3] - ox)[:, None] * ix
    tminx = torch.minimum(t1, t2)
    tmaxx = torch.maximum(t1, t2, out=t1)
    t2 = (b[..., 2] - oz)[:, None] * iz
    t3 = (b[..., 5] - oz)[:, None] * iz
    tminz = torch.minimum(t2, t3)
    tmaxz = torch.maximum(t2, t3, out=t2)
    xface = tminx > tminz
    tin = torch.maximum(tminx, tminz, out=tminx)
    tout = torch.minimum(tmaxx, tmaxz, out=tmaxx)
    return tin, tout, xface


def cast_columns(scene: SceneBatch, pos: torch.Tensor, yaw: torch.Tensor, width: int, hfov_deg: float = 90.0,
                 num_views: int = 12, num_layers: int = 2) -> ColumnHits:
    """Cast one ray per column of each view for K agents (``pos`` [K,3], ``yaw`` [K]); ``scene`` has K rows."""
    dx, dz, f = _rays(yaw, width, hfov_deg, num_views)
    eps = 1e-9
    ix = (1.0 / torch.where(dx.abs() < eps, torch.full_like(dx, eps), dx))[..., None]
    iz = (1.0 / torch.where(dz.abs() < eps, torch.full_like(dz, eps), dz))[..., None]
    ox, oz = pos[:, 0:1].float(), pos[:, 2:3].float()
    nw = scene.n_wall_slots
    tin, tout, xface = _slab(scene.boxes[:, :nw], ox, oz, ix, iz)
    hit = (tout > tin) & (tout > 1e-4) & scene.box_valid[:, None, :nw]
    s_wall, wi = torch.where(hit, tin, _INF).min(dim=-1)
    wall_xface = xface.gather(-1, wi[..., None])[..., 0]
    tin, tout, xface = _slab(scene.boxes[:, nw:], ox, oz, ix, iz)
    hit = (tout > tin) & (tout > 1e-4) & (tin < s_wall[..., None]) & scene.box_valid[:, None, nw:]
    s_o = torch.where(hit, tin.clamp_(min=1e-3), _INF)
    L = min(num_layers, s_o.shape[-1])
    s_in, oi = s_o.topk(L, dim=-1, largest=False, sorted=True)
    return ColumnHits(dx=dx, dz=dz, f=f, s_wall=s_wall, wall_xface=wall_xface, layer_s_in=s_in,
                      layer_s_out=tout.gather(-1, oi), layer_box=oi + nw, layer_xface=xface.gather(-1, oi))


def _gather_k(t: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """t [K,S] gathered by idx [K,...] -> idx's shape."""
    return t.gather(1, idx.reshape(idx.shape[0], -1)).reshape(idx.shape)


def _flat_gather(t: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``t.reshape(-1)[idx]`` via ``gather`` (several times faster than advanced indexing on CPU)."""
    return t.reshape(1, -1).gather(1, idx.reshape(1, -1)).reshape(idx.shape)


def _background(yc, sfc, sw, base, wall_tab, floor_tab, fox, foz, dx, dz, frow, ceil_row, hc: float, texel: float,
                fzn: int, fl: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-pixel wall / floor / ceiling colour and depth [N,H] of N columns (see ``_fill``)."""
    N, H = sw.shape[0], yc.shape[0]
    K, R = dx.shape
    ky = WALL_NY / WALL_HEIGHT_M
    yrow = torch.addcmul(torch.full((1,), hc * ky), yc * ky, sw)  # [N,H] wall texture row of each pixel
    in_wall = (yrow >= 0) & (yrow < WALL_NY)
    depth = torch.where(in_wall, sw, sfc)
    colour = _flat_gather(wall_tab, yrow.long().clamp_(0, WALL_NY - 1).add_(base))
    # floor points beyond the wall are clamped to it, so every index stays inside the floor texture
    sf = torch.minimum((sfc[fl:] / texel)[None], (sw / texel).reshape(K, R, 1))
    fi = torch.addcmul(fox, dx[..., None], sf).long()
    fj = torch.addcmul(foz, dz[..., None], sf).long()
    bg = torch.cat([ceil_row.expand(N, fl), _flat_gather(floor_tab, fi * fzn + fj + frow).reshape(N, -1)], dim=1)
    return torch.where(in_wall, colour, bg), depth


def _fill(scene: SceneBatch, pos: torch.Tensor, hits: ColumnHits, H: int, hc: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Packed colour [N,H] int32 and z-depth [N,H] of the K x R columns of ``hits``."""
    K, R = hits.dx.shape
    N = K * R
    f, Hw = hits.f, WALL_HEIGHT_M
    yc = (H / 2 - (torch.arange(H, dtype=torch.float32) + 0.5)) / f  # [H] row tangents (up positive)
    inv_yc = 1.0 / yc
    sfc = torch.where(yc < 0, -hc * inv_yc, (Hw - hc) * inv_yc)  # floor / ceiling z-depth per row
    fl = int((yc >= 0).sum())  # rows [0, fl) look up (ceiling), [fl, H) down (floor)
    # ---- per-column wall material (room type of the side facing the camera, position along the wall, shade)
    sw = hits.s_wall.reshape(N, 1)
    ox, oz = pos[:, 0:1].float(), pos[:, 2:3].float()
    hx = ox + hits.s_wall * hits.dx
    hz = oz + hits.s_wall * hits.dz
    xf = hits.wall_xface
    px = torch.where(xf, hx - 0.1 * torch.sign(hits.dx), hx)  # a point in front of the hit face
    pz = torch.where(xf, hz, hz - 0.1 * torch.sign(hits.dz))
    g = scene.room_grid
    gi = ((px - scene.grid_origin[:, 0:1]) / scene.grid_cell).long().clamp_(0, g.shape[1] - 1)
    gj = ((pz - scene.grid_origin[:, 1:2]) / scene.grid_cell).long().clamp_(0, g.shape[2] - 1)
    grow = (scene.scene_row * (g.shape[1] * g.shape[2]))[:, None]
    rtype = _gather_k(scene.room_type, _flat_gather(g, grow + gi * g.shape[2] + gj))
    a = torch.where(xf, hz, hx)
    aidx = ((a / WALL_PERIOD_M).frac().abs() * WALL_NA).long().clamp_(0, WALL_NA - 1)
    wshade = torch.where(xf, 0.8, 1.0) / (1.0 + 0.045 * hits.s_wall)
    lvl = ((wshade - _SHADE_LO) * ((_NS - 1) / (_SHADE_HI - _SHADE_LO))).round().long().clamp_(0, _NS - 1)
    T = int(_shaded_wall_table().numel() // (_NS * WALL_NA * WALL_NY))
    base = (((lvl * T + rtype) * WALL_NA + aidx) * WALL_NY).reshape(N, 1)
    # ---- per-pixel background: wall span, else floor (texture) or ceiling
    tex = scene.floor
    fxn, fzn = tex.shape[1], tex.shape[2]
    fox = ((ox - scene.floor_origin[:, 0:1]) / scene.floor_texel)[..., None]  # [K,1,1]
    foz = ((oz - scene.floor_origin[:, 1:2]) / scene.floor_texel)[..., None]
    frow = (scene.scene_row * (fxn * fzn))[:, None, None]
    ceil_row = _shade_packed(torch.full((fl,), (236 << 16) | (236 << 8) | 232, dtype=torch.int32),
                             0.97 / (1.0 + 0.045 * sfc[:fl]))
    colour, depth = _background(yc, sfc, sw, base, _shaded_wall_table(), tex.reshape(-1), fox, foz,
                                hits.dx, hits.dz, frow, ceil_row, hc, scene.floor_texel, fzn, fl)
    # ---- partial boxes, far to near, only on the columns that have them
    for li in reversed(range(hits.layer_s_in.shape[-1])):
        s_in = hits.layer_s_in[..., li].reshape(N)
        cols = torch.nonzero(s_in < _INF).squeeze(1)
        if cols.numel() == 0:
            continue
        bi = hits.layer_box[..., li]
        y0 = _gather_k(scene.boxes[..., 1], bi).reshape(N)[cols, None]
        y1 = _gather_k(scene.boxes[..., 4], bi).reshape(N)[cols, None]
        si = s_in[cols, None]
        so = hits.layer_s_out[..., li].reshape(N)[cols, None]
        xfl = hits.layer_xface[..., li].reshape(N)[cols, None]
        side = _shade_packed(_gather_k(scene.rgb, bi).reshape(N)[cols, None],
                             torch.where(xfl, 0.78, 0.95) / (1.0 + 0.045 * si))
        lid_c = _shade_packed(_gather_k(scene.top, bi).reshape(N)[cols, None],
                              torch.where(y1 < hc, 1.02, 0.6) / (1.0 + 0.045 * si))
        yf = torch.addcmul(torch.full((1,), hc), yc, si)
        yb = torch.addcmul(torch.full((1,), hc), yc, so)
        front = (yf >= y0) & (yf <= y1)
        lid = ((yf > y1) & (yb <= y1)) | ((yf < y0) & (yb >= y0))
        dlid = torch.where(yc < 0, y1 - hc, y0 - hc) * inv_yc
        colour[cols] = torch.where(front, side, torch.where(lid, lid_c, colour[cols]))
        depth[cols] = torch.where(front, si, torch.where(lid, dlid, depth[cols]))
    return colour, depth


def render_panorama(scene: SceneBatch, pos: torch.Tensor, yaw: torch.Tensor, *, width: int = 64,
                    height: int | None = None, hfov_deg: float = 90.0, sensor_height_m: float = 1.25,
                    depth_min_m: float = 0.0, depth_max_m: float = 10.0, num_views: int = 12, num_layers: int = 2,
                    timings: dict[str, float] | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Render the panoramas of K agents: RGB [K,V,3,H,W] uint8 and z-depth [K,V,1,H,W] float metres.

    ``scene`` has one row per agent. View v looks at heading ``yaw + v * 360/V deg`` (counter-clockwise, view
    0 = the agent's heading); ``timings`` (if given) accumulates seconds in ``"cast"`` and ``"shade"``.
    """
    H = height or width
    K, V, C = pos.shape[0], num_views, width
    rgb = torch.empty((K, V, 3, H, C), dtype=torch.uint8)
    depth = torch.empty((K, V, 1, H, C), dtype=torch.float32)
    step = max(1, _CHUNK_PIXELS // (V * C * H))
    t_cast = t_fill = 0.0
    for k0 in range(0, K, step):
        k1 = min(K, k0 + step)
        sub = scene.index(torch.arange(k0, k1)) if (k0, k1) != (0, K) else scene
        t0 = time.perf_counter()
        hits = cast_columns(sub, pos[k0:k1], yaw[k0:k1], width, hfov_deg, num_views, num_layers)
        t1 = time.perf_counter()
        colour, d = _fill(sub, pos[k0:k1], hits, H, float(sensor_height_m))
        kc = k1 - k0
        u8 = colour.view(torch.uint8).view(kc, V, C, H, 4)
        for c, byte in ((0, 2), (1, 1), (2, 0)):  # little-endian packed (r << 16 | g << 8 | b)
            rgb[k0:k1, :, c].copy_(u8[..., byte].transpose(-1, -2))
        depth[k0:k1, :, 0].copy_(d.clamp_(depth_min_m, depth_max_m).view(kc, V, C, H).transpose(-1, -2))
        t_cast += t1 - t0
        t_fill += time.perf_counter() - t1
    if timings is not None:
        timings["cast"] = timings.get("cast", 0.0) + t_cast
        timings["shade"] = timings.get("shade", 0.0) + t_fill
    return rgb, depth


def visible_objects(scene: SceneBatch, pos: torch.Tensor, yaw: torch.Tensor, width: int = 32,
                    hfov_deg: float = 90.0, num_layers: int = 3) -> torch.Tensor:
    """Object index seen in each panorama column: [K, 12*width, L] long, -1 where none.

    A layer counts as seen unless a nearer layer in the same column is at least as tall (it hides it from a
    camera above both); walls close the column. Lintels are not objects.
    """
    hits = cast_columns(scene, pos, yaw, width, hfov_deg, 12, num_layers)
    bi = hits.layer_box
    obj = _gather_k(scene.obj, bi)
    top = _gather_k(scene.boxes[..., 4], bi)
    present = hits.layer_s_in < _INF
    hidden = torch.zeros_like(present)
    for li in range(1, bi.shape[-1]):
        hidden[..., li] = (present[..., :li] & (top[..., :li] >= top[..., li:li + 1])).any(-1)
    keep = present & ~hidden & (_gather_k(scene.kind, bi) == 2)
    return torch.where(keep, obj, torch.full_like(obj, -1))
