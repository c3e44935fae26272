"""View-featuriser protocol: one frozen feature vector per panorama view (docs/architecture.md §4.1).

A featuriser turns the 12-view panorama of K agents into ``rgb_feats [K,12,Fr]`` and ``depth_feats [K,12,Fd]``.
Image backends (``HouseSim``) render the panorama once per env step and pass it in as ``views``; image-less
backends (``MP3DGraphSim``'s "blind" featuriser) ignore ``views`` and read ``sim`` instead. The env renders only
when ``needs_views`` is True for the featuriser or the waypoint predictor.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import torch

from etp_rl.sim.base import Simulator

__all__ = ["PanoramaViews", "ViewFeaturizer", "render_panorama"]


class PanoramaViews(NamedTuple):
    """A rendered panorama: RGB ``[K,12,3,H,W]`` uint8 and z-depth ``[K,12,1,H,W]`` float metres."""

    rgb: torch.Tensor
    depth: torch.Tensor


@runtime_checkable
class ViewFeaturizer(Protocol):
    """Frozen per-view encoder. ``rgb_dim`` / ``depth_dim`` are the feature sizes Fr / Fd."""

    rgb_dim: int
    depth_dim: int
    needs_views: bool

    def __call__(
        self, sim: Simulator, idx: torch.Tensor, views: PanoramaViews | None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Features of agents ``idx`` [K]: ``(rgb_feats [K,12,Fr], depth_feats [K,12,Fd])`` float32."""
        ...


def render_panorama(sim: Simulator, idx: torch.Tensor) -> PanoramaViews:
    """``sim.panorama(idx)`` as a :class:`PanoramaViews`, with a shape check naming the backend."""
    rgb, depth = sim.panorama(idx)
    k = idx.numel()
    if rgb.shape[:3] != (k, 12, 3) or depth.shape[:3] != (k, 12, 1):
        raise ValueError(
            f"{type(sim).__name__}.panorama returned rgb {tuple(rgb.shape)} / depth {tuple(depth.shape)}; "
            f"expected [K={k},12,3,H,W] and [K,12,1,H,W]"
        )
    return PanoramaViews(rgb, depth)
