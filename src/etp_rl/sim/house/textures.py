"""Baked material textures, packed as int32 RGB (``r << 16 | g << 8 | b``) for one-gather lookups.

* floors: one texture per house at 2.5 cm texels: the room type's floor colour with planks, tiles, carpet
  noise or stone slabs;
* walls: one global table per room type over (position along the wall mod 0.6 m, height): paint, tiles,
  wallpaper stripes, wainscoting, and a skirting board.
"""

from __future__ import annotations

import numpy as np
import torch

from etp_rl.sim.house.catalog import ROOM_STYLES, ROOM_TYPES, WALL_HEIGHT_M
from etp_rl.sim.house.layout import House

__all__ = ["FLOOR_TEXEL_M", "WALL_NA", "WALL_NY", "WALL_PERIOD_M", "bake_floor", "pack_rgb", "wall_table"]

FLOOR_TEXEL_M = 0.025
WALL_PERIOD_M = 0.6
WALL_NA = 24
WALL_NY = 100


def pack_rgb(rgb: np.ndarray) -> np.ndarray:
    """[..., 3] 0-255 -> [...] int32 packed."""
    c = np.clip(np.rint(rgb), 0, 255).astype(np.int32)
    return (c[..., 0] << 16) | (c[..., 1] << 8) | c[..., 2]


def _hash(i: np.ndarray, j: np.ndarray, seed: int) -> np.ndarray:
    """Deterministic pseudo-random in [0, 1) per integer cell."""
    h = (i.astype(np.int64) * 73856093) ^ (j.astype(np.int64) * 19349663) ^ (seed * 83492791)
    h = (h ^ (h >> 13)) * 1274126177
    return ((h ^ (h >> 16)) & 0xFFFF).astype(np.float32) / 65536.0


def bake_floor(house: House, texel_m: float = FLOOR_TEXEL_M) -> tuple[np.ndarray, tuple[float, float]]:
    """Packed floor texture [nx, nz] int32 covering the house (one-texel-free margin), and its origin (x, z)."""
    W, D = house.size
    ox, oz = -0.1, -0.1
    nx, nz = int(np.ceil((W + 0.2) / texel_m)), int(np.ceil((D + 0.2) / texel_m))
    X, Z = np.meshgrid(ox + (np.arange(nx) + 0.5) * texel_m, oz + (np.arange(nz) + 0.5) * texel_m, indexing="ij")
    room = house.room_at(X, Z)
    types = np.array([ROOM_TYPES.index("outside")] + [ROOM_TYPES.index(r.type) for r in house.rooms])
    t = types[room + 1]
    base = np.zeros((nx, nz, 3), np.float32)
    kind = np.zeros((nx, nz), np.int64)
    for ti, name in enumerate(ROOM_TYPES):
        m = t == ti
        base[m] = ROOM_STYLES[name].floor_rgb
        kind[m] = ROOM_STYLES[name].floor_texture
    shade = np.ones((nx, nz), np.float32)
    s = house.seed % 1000
    # 0 planks: 0.18 m boards along z, staggered 1.2 m joints, per-board tone
    bx = np.floor(X / 0.18)
    bz = np.floor(Z / 1.2 + 0.37 * bx)
    plank = 0.86 + 0.22 * _hash(bx, bz, s)
    plank = np.where((X / 0.18 - bx) < 0.08, 0.62, plank)
    plank = np.where((Z / 1.2 + 0.37 * bx - bz) < 0.02, 0.7, plank)
    # 1 tiles: 0.4 m with grout
    tile = np.where(((X / 0.4) % 1 < 0.05) | ((Z / 0.4) % 1 < 0.05), 0.72, 0.97 + 0.06 * _hash(np.floor(X / 0.4),
                                                                                              np.floor(Z / 0.4), s))
    # 2 carpet: fine noise
    carpet = 0.9 + 0.16 * _hash(np.floor(X / 0.05), np.floor(Z / 0.05), s)
    # 3 stone slabs 0.6 m
    stone = np.where(((X / 0.6) % 1 < 0.03) | ((Z / 0.6) % 1 < 0.03), 0.6,
                     0.8 + 0.3 * _hash(np.floor(X / 0.6), np.floor(Z / 0.6), s))
    for k, pat in enumerate((plank, tile, carpet, stone)):
        shade = np.where(kind == k, pat, shade)
    return pack_rgb(base * shade[..., None]), (ox, oz)


def wall_table() -> torch.Tensor:
    """Packed wall texture table [num_room_types * WALL_NA * WALL_NY] int32, index (type, a, y)."""
    a = (np.arange(WALL_NA) + 0.5) * WALL_PERIOD_M / WALL_NA
    y = (np.arange(WALL_NY) + 0.5) * WALL_HEIGHT_M / WALL_NY
    A, Y = np.meshgrid(a, y, indexing="ij")
    out = np.zeros((len(ROOM_TYPES), WALL_NA, WALL_NY), np.int32)
    for ti, name in enumerate(ROOM_TYPES):
        st = ROOM_STYLES[name]
        base = np.asarray(st.wall_rgb, np.float32)
        shade = 0.93 + 0.07 * Y / WALL_HEIGHT_M
        if st.wall_texture == 1:  # 0.3 m tiles up to 1.5 m
            grout = ((A / 0.3) % 1 < 0.06) | ((Y / 0.3) % 1 < 0.06)
            shade = np.where((Y < 1.5) & grout, 0.75, shade)
            shade = np.where(Y >= 1.5, shade * 0.92, shade)
        elif st.wall_texture == 2:  # wallpaper stripes
            shade = np.where((A / 0.3) % 1 < 0.5, shade * 0.88, shade)
        elif st.wall_texture == 3:  # wainscoting below 0.9 m with a rail
            shade = np.where(Y < 0.9, 0.72 + 0.05 * ((A / 0.3) % 1 < 0.08), shade)
            shade = np.where((Y > 0.87) & (Y < 0.93), 0.55, shade)
        rgb = base * shade[..., None]
        skirting = Y < 0.1
        rgb[skirting] = (245, 245, 240) if st.wall_texture != 3 else (90, 60, 40)
        out[ti] = pack_rgb(rgb)
    return torch.from_numpy(out.reshape(-1))
