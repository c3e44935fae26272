"""Depth-geometric waypoint predictor: free-space peaks from the 12 depth views, no training.

Per pixel of each z-depth view the hit point is back-projected (pinhole, HFOV from ``SimSettings``, camera at
``sensor_height_m``): a pixel whose hit lies between ``obstacle_min_height_m`` and ``obstacle_max_height_m``
above the floor is an obstacle at horizontal range r = z·sqrt(1 + x_c²). Per image column the free range is the
nearest obstacle (the sensor range if none); columns are binned into the 120 clockwise 3° angle bins
(``scatter_reduce`` amin over all views, overlaps included), holes filled from neighbours, and the result eroded
over ±``erode_bins`` to leave room for the agent's body. Cell (a, k) is navigable when (k+1)·0.25 m ≤
free(a) − ``clearance_m``. Logits of navigable cells favour open directions (seeing far: doors, corridors)
and the farthest reachable distance; the rest are −inf. Decoding is the reference NMS (``nms.py``).
"""

from __future__ import annotations

import math

import numba
import numpy as np
import torch

from etp_rl.nav.waypoints.base import (
    DIST_BIN_M, NUM_ANGLE_BINS, NUM_DIST_BINS, Candidates, bins_to_candidates,
)
from etp_rl.nav.waypoints.nms import nms_peaks, sample_in_sector
from etp_rl.perception.base import PanoramaViews
from etp_rl.sim.base import Simulator

__all__ = ["DepthGeometricPredictor", "free_range_per_angle", "free_range_per_angle_torch",
           "heatmap_from_free_range"]


def _column_geometry(nv: int, h: int, w: int, hfov_deg: float, dev: torch.device):
    """Row tangents yc [H], range factors sqrt(1 + xc^2) [W] and angle bins [12,W] of the views' columns."""
    f = (w / 2) / math.tan(math.radians(hfov_deg) / 2)
    xc = (torch.arange(w, device=dev, dtype=torch.float32) + 0.5 - w / 2) / f  # [W] right = clockwise
    yc = (torch.arange(h, device=dev, dtype=torch.float32) + 0.5 - h / 2) / f  # [H] down positive
    cw_deg = -30.0 * torch.arange(nv, device=dev, dtype=torch.float32)[:, None] + torch.rad2deg(torch.atan(xc))
    bins = torch.remainder(torch.round(cw_deg / 3.0), NUM_ANGLE_BINS).long()  # [12,W]
    return yc, torch.sqrt(1 + xc * xc), bins


def _fill_holes(out: torch.Tensor, max_depth_m: float) -> torch.Tensor:
    for _ in range(4):  # fill bins no column landed in (small renders) from their neighbours
        hole = torch.isinf(out)
        if not hole.any():
            break
        out = torch.where(hole, torch.minimum(out.roll(1, 1), out.roll(-1, 1)), out)
    return out.clamp_max(max_depth_m)


def free_range_per_angle_torch(
    depth: torch.Tensor,
    *,
    hfov_deg: float,
    sensor_height_m: float,
    max_depth_m: float,
    obstacle_min_height_m: float = 0.15,
    obstacle_max_height_m: float = 1.6,
) -> torch.Tensor:
    """Eager-torch reference of ``free_range_per_angle`` (same arguments and bits; kept for the tests)."""
    k, nv, _, h, w = depth.shape
    yc, sq, bins = _column_geometry(nv, h, w, hfov_deg, depth.device)
    z = depth[:, :, 0].float()  # [K,12,H,W]
    height = sensor_height_m - z * yc[:, None]  # hit height above the floor
    rng = z * sq  # horizontal range
    hit = (z < max_depth_m * 0.999) & (height > obstacle_min_height_m) & (height < obstacle_max_height_m)
    col_free = torch.where(hit, rng, torch.full_like(rng, max_depth_m)).amin(2)  # [K,12,W]
    out = torch.full((k, NUM_ANGLE_BINS), float("inf"), device=depth.device)
    out.scatter_reduce_(1, bins.flatten()[None].expand(k, -1), col_free.flatten(1), reduce="amin")
    return _fill_holes(out, max_depth_m)


@numba.njit(cache=True, nogil=True)
def _free_range_kernel(z, yc, sq, bins, thr, hmin, hmax, sensor_h, far, out):  # pragma: no cover - compiled
    """Per-bin minimum over columns of the nearest obstacle range; float32 throughout, in the torch order."""
    K, V, H, W = z.shape
    for k in range(K):
        for v in range(V):
            for x in range(W):
                m = far
                s = sq[x]
                for y in range(H):
                    zz = z[k, v, y, x]
                    height = sensor_h - zz * yc[y]
                    if zz < thr and height > hmin and height < hmax:
                        r = zz * s
                        if r < m:
                            m = r
                b = bins[v, x]
                if m < out[k, b]:
                    out[k, b] = m


def free_range_per_angle(
    depth: torch.Tensor,
    *,
    hfov_deg: float,
    sensor_height_m: float,
    max_depth_m: float,
    obstacle_min_height_m: float = 0.15,
    obstacle_max_height_m: float = 1.6,
) -> torch.Tensor:
    """Free horizontal range [K,120] (metres) per clockwise 3° bin from z-depth views [K,12,1,H,W].

    One fused pass per pixel (numba) on CPU, bit-equal to ``free_range_per_angle_torch``: the thresholds are
    compared in float32, as torch does with Python scalars.
    """
    if depth.device.type != "cpu":
        return free_range_per_angle_torch(depth, hfov_deg=hfov_deg, sensor_height_m=sensor_height_m,
                                          max_depth_m=max_depth_m, obstacle_min_height_m=obstacle_min_height_m,
                                          obstacle_max_height_m=obstacle_max_height_m)
    k, nv, _, h, w = depth.shape
    yc, sq, bins = _column_geometry(nv, h, w, hfov_deg, depth.device)
    z = depth[:, :, 0].float().contiguous()
    out = torch.full((k, NUM_ANGLE_BINS), float("inf"))
    f32 = np.float32
    _free_range_kernel(z.numpy(), yc.numpy(), sq.numpy(), bins.numpy(), f32(max_depth_m * 0.999),
                       f32(obstacle_min_height_m), f32(obstacle_max_height_m), f32(sensor_height_m),
                       f32(max_depth_m), out.numpy())
    return _fill_holes(out, max_depth_m)


def heatmap_from_free_range(
    free: torch.Tensor,
    *,
    clearance_m: float = 0.25,
    erode_bins: int = 2,
    min_dist_bin: int = 1,
    open_cap_m: float = 8.0,
    open_weight: float = 8.0,
    dist_weight: float = 4.0,
    smooth_bins: int = 4,
) -> torch.Tensor:
    """Logits [K,120,12] from free range [K,120]: −inf where not navigable (see module docstring).

    Openness is the free range capped at ``open_cap_m`` and averaged over ±``smooth_bins`` (circular), so
    peaks sit at the centres of openings rather than at their edges.
    """
    fe = free
    for s in range(1, erode_bins + 1):  # circular erosion: a direction is as free as its tightest neighbour
        fe = torch.minimum(fe, torch.minimum(free.roll(s, 1), free.roll(-s, 1)))
    dists = (torch.arange(NUM_DIST_BINS, device=free.device, dtype=torch.float32) + 1) * DIST_BIN_M  # [12]
    nav = dists[None, None] <= (fe - clearance_m)[..., None]  # [K,120,12]
    nav[..., :min_dist_bin] = False
    capped = free.clamp_max(open_cap_m) / open_cap_m
    openness = sum(capped.roll(s, 1) for s in range(-smooth_bins, smooth_bins + 1)) / (2 * smooth_bins + 1)
    openness = openness[..., None]
    logits = open_weight * openness + dist_weight * dists / dists[-1]
    return logits.masked_fill(~nav, float("-inf"))


class DepthGeometricPredictor:
    """Training-free waypoint predictor (docs/architecture.md §4.2) reading the depth views; ≤ ``max_candidates`` peaks.

    Args:
        clearance_m: free space kept beyond a waypoint (agent radius + margin).
        erode_bins: ± angle bins (3° each) a direction must stay free over.
        min_dist_bin: the nearest allowed distance bin (1 -> 0.5 m).
        obstacle_min_height_m / obstacle_max_height_m: heights above the floor that block the agent.
        nms_angle_halfwidth: NMS suppression half-width in angle bins. The reference's 5 (±15°) suits a peaky
            learned heatmap; free-space scores are flat along walls, so the default here is 8 (±24°) to spread
            the 5 candidates around the agent.
    """

    needs_views = True

    def __init__(
        self,
        *,
        max_candidates: int = 5,
        clearance_m: float = 0.25,
        erode_bins: int = 2,
        min_dist_bin: int = 1,
        obstacle_min_height_m: float = 0.15,
        obstacle_max_height_m: float = 1.6,
        open_cap_m: float = 8.0,
        nms_angle_halfwidth: float = 8.0,
    ) -> None:
        self.max_candidates = max_candidates
        self.clearance_m, self.erode_bins, self.min_dist_bin = clearance_m, erode_bins, min_dist_bin
        self.obstacle_min_height_m, self.obstacle_max_height_m = obstacle_min_height_m, obstacle_max_height_m
        self.open_cap_m = open_cap_m
        self.nms_sigma = (7.0, nms_angle_halfwidth)

    def heatmap(self, sim: Simulator, views: PanoramaViews) -> torch.Tensor:
        """Logits [K,120,12] (−inf = not navigable)."""
        s = sim.settings
        free = free_range_per_angle(
            views.depth, hfov_deg=s.hfov_deg, sensor_height_m=s.sensor_height_m, max_depth_m=s.depth_max_m,
            obstacle_min_height_m=self.obstacle_min_height_m, obstacle_max_height_m=self.obstacle_max_height_m,
        )
        return heatmap_from_free_range(
            free, clearance_m=self.clearance_m, erode_bins=self.erode_bins, min_dist_bin=self.min_dist_bin,
            open_cap_m=self.open_cap_m,
        )

    @torch.inference_mode()
    def __call__(
        self,
        sim: Simulator,
        idx: torch.Tensor,
        views: PanoramaViews | None,
        *,
        augment: bool = False,
        generator: torch.Generator | None = None,
    ) -> Candidates:
        if views is None:
            raise ValueError("DepthGeometricPredictor needs the rendered depth views")
        logits = self.heatmap(sim, views)
        a, d, m = nms_peaks(logits, self.max_candidates, self.nms_sigma)
        if augment:
            a, d = sample_in_sector(logits, a, m, generator)
        return bins_to_candidates(a, d, m)
