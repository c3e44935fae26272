"""VLN-CE low-level motion, batched: FORWARD 0.25 m, TURN_LEFT/RIGHT by the turn angle, STOP.

The forward move is checked against obstacle footprints inflated by the agent radius (exact clearance,
``occupancy.clearance_torch``) at sub-steps of <= 1 cm. Without sliding the agent advances to the last free
sub-step on the straight line (stops at the wall). With sliding it advances to the contact point, then moves
the rest of the step along the surface: projected on a free axis (walls and furniture are axis-aligned boxes)
or on the tangent at the contact (the rounded corners of the inflated boxes), whichever gets further.
A step counts as collided when (squared distance moved) + 1e-5 < (squared distance requested), as in
habitat-sim.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import torch

from etp_rl.sim.base import MOVE_FORWARD, TURN_LEFT, TURN_RIGHT
from etp_rl.sim.house.occupancy import clearance_torch

__all__ = ["forward_vectors", "free_fraction_torch", "step_motion", "turned_yaw"]

_SUB_M = 0.01


def turned_yaw(yaw: torch.Tensor, actions: torch.Tensor, turn_angle_deg: float) -> torch.Tensor:
    """Yaws [K] after ``actions`` [K]: TURN_LEFT adds, TURN_RIGHT subtracts the turn angle; wrapped to [0, 2 pi)."""
    turn = math.radians(turn_angle_deg)
    yaw = torch.where(actions == TURN_LEFT, yaw + turn, yaw)
    yaw = torch.where(actions == TURN_RIGHT, yaw - turn, yaw)
    return torch.remainder(yaw, 2 * math.pi)


def forward_vectors(yaw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Forward (x, z) components (-sin yaw, -cos yaw)."""
    return -torch.sin(yaw), -torch.cos(yaw)


@numba.njit(cache=True)
def _free_count_kernel(rects, valid, x0, z0, mx, mz, thr, n):  # pragma: no cover - compiled
    """Number of leading free sub-steps s = 1..n of each row (see ``_free_fraction``); float32 throughout, in
    the order of the torch expressions it replaces (no FMA contraction), so the same bits."""
    K, N = valid.shape
    out = np.zeros(K, np.int64)
    half, zero, fn = np.float32(0.5), np.float32(0.0), np.float32(n)
    for k in range(K):
        for s in range(1, n + 1):
            t = np.float32(s) / fn
            px = x0[k] + mx[k] * t
            pz = z0[k] + mz[k] * t
            best = np.float32(np.inf)
            for j in range(N):
                if not valid[k, j]:
                    continue
                r0, r1, r2, r3 = rects[k, j, 0], rects[k, j, 1], rects[k, j, 2], rects[k, j, 3]
                dx = abs(px - half * (r0 + r2)) - half * (r2 - r0)
                dz = abs(pz - half * (r1 + r3)) - half * (r3 - r1)
                dx = max(zero, dx)
                dz = max(zero, dz)
                d2 = dx * dx + dz * dz
                best = min(best, d2)
            if not np.sqrt(best) >= thr:
                break
            out[k] = s
    return out


def free_fraction_torch(rects, valid, x0, z0, mx, mz, radius, n) -> torch.Tensor:
    """``_free_fraction`` as a [K,n,N] torch broadcast: the readable reference of the numba kernel (same bits)."""
    t = torch.arange(1, n + 1, dtype=torch.float32) / n
    px = x0[:, None] + mx[:, None] * t
    pz = z0[:, None] + mz[:, None] * t
    ok = clearance_torch(rects, valid, px, pz) >= radius - 1e-6  # sub-step s free
    prefix = torch.cumprod(ok.to(torch.int32), dim=1)  # free up to s
    return prefix.sum(1).float() / n


def _free_fraction(rects, valid, x0, z0, mx, mz, radius, n) -> torch.Tensor:
    """Largest fraction t in {0, 1/n, ..., 1} such that every sub-step up to t is free: [K].

    Sub-step s is at ``(x0, z0) + (s / n) (mx, mz)``; free = exact clearance (``occupancy.clearance_torch``)
    >= radius - 1e-6. One fused numba loop (~10x faster than the [K,n,N] torch broadcast ``free_fraction_torch``;
    same bits, checked in ``tests/sim/test_house_motion_numba.py``).
    """
    if not x0.numel():
        return torch.zeros(0)
    f32 = np.float32
    cnt = _free_count_kernel(rects.detach().numpy().astype(f32, copy=False), valid.numpy(), x0.numpy(), z0.numpy(),
                             mx.numpy(), mz.numpy(), f32(radius - 1e-6), int(n))
    return torch.from_numpy(cnt).float() / n


def _contact_normal(rects, valid, x, z) -> tuple[torch.Tensor, torch.Tensor]:
    """Unit normal [K] from the nearest obstacle footprint towards the points ``x, z`` [K]."""
    qx = torch.maximum(torch.minimum(x[:, None], rects[..., 2]), rects[..., 0])
    qz = torch.maximum(torch.minimum(z[:, None], rects[..., 3]), rects[..., 1])
    d2 = ((x[:, None] - qx) ** 2 + (z[:, None] - qz) ** 2).masked_fill(~valid, float("inf"))
    j = d2.argmin(dim=1, keepdim=True)
    ex = x - qx.gather(1, j)[:, 0]
    ez = z - qz.gather(1, j)[:, 0]
    norm = torch.hypot(ex, ez).clamp(min=1e-9)
    return ex / norm, ez / norm


def step_motion(rects: torch.Tensor, valid: torch.Tensor, pos: torch.Tensor, yaw: torch.Tensor,
                actions: torch.Tensor, *, forward_step_m: float, turn_angle_deg: float, radius: float,
                allow_sliding: bool) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Apply ``actions`` [K] to agents at ``pos`` [K,3], ``yaw`` [K] with obstacles ``rects`` [K,N,4] /
    ``valid`` [K,N] of every agent, or [F,N,4] / [F,N] of just the F agents whose action is FORWARD (in order;
    lets callers skip gathering obstacles they do not need, e.g. none for a batch of turns).

    Returns new positions [K,3], new yaws [K] (wrapped to [0, 2 pi)) and ``collided`` [K] bool.
    """
    pos = pos.clone()
    yaw = turned_yaw(yaw, actions, turn_angle_deg)
    collided = torch.zeros(pos.shape[0], dtype=torch.bool)
    fwd = torch.nonzero(actions == MOVE_FORWARD).squeeze(1)
    if fwd.numel():
        r, v = (rects, valid) if rects.shape[0] == fwd.numel() else (rects[fwd], valid[fwd])
        x0, z0 = pos[fwd, 0], pos[fwd, 2]
        fx, fz = forward_vectors(yaw[fwd])
        mx, mz = fx * forward_step_m, fz * forward_step_m
        n = max(1, math.ceil(forward_step_m / _SUB_M))
        t = _free_fraction(r, v, x0, z0, mx, mz, radius, n)
        nx, nz = x0 + mx * t, z0 + mz * t
        if allow_sliding:
            blocked = t < 1.0
            if bool(blocked.any()):
                # slide: from the contact point, the rest of the move projected on the free axis
                rx, rz = mx * (1 - t), mz * (1 - t)
                zero = torch.zeros_like(mx)
                tx = _free_fraction(r, v, nx, nz, rx, zero, radius, n)
                tz = _free_fraction(r, v, nx, nz, zero, rz, radius, n)
                # ... or on the tangent of the contact (rounded corners of the inflated boxes)
                cnx, cnz = _contact_normal(r, v, nx, nz)
                dot = (rx * cnx + rz * cnz).clamp(max=0.0)
                sx, sz = rx - dot * cnx, rz - dot * cnz
                ts = _free_fraction(r, v, nx, nz, sx, sz, radius, n)
                dxa, dza = (rx * tx).abs(), (rz * tz).abs()
                dta = torch.hypot(sx, sz) * ts
                use_t = blocked & (dta > torch.maximum(dxa, dza) + 1e-6)
                use_x = blocked & ~use_t & (dxa >= dza)
                use_z = blocked & ~use_t & ~use_x
                nx, nz = (torch.where(use_t, nx + sx * ts, torch.where(use_x, nx + rx * tx, nx)),
                          torch.where(use_t, nz + sz * ts, torch.where(use_z, nz + rz * tz, nz)))
        moved2 = (nx - x0) ** 2 + (nz - z0) ** 2
        collided[fwd] = moved2 + 1e-5 < forward_step_m ** 2
        pos[fwd, 0], pos[fwd, 2] = nx, nz
    return pos, yaw, collided
