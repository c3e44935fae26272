"""A featuriser that remembers the features of the panoramas it has seen (``env.perception.feature_cache``).

A frozen encoder gives a panorama the same features every time, so they need computing once. Training revisits
panoramas across steps: every episode start is seen again by each selection evaluation, GRPO groups re-sample
the same train episodes, and a greedy agent walks much the same path from one evaluation to the next.
``CachedFeaturizer`` wraps any featuriser that reads rendered views. It keys each panorama by a digest of its
rendered RGB and depth bytes, encodes only the panoramas it has not kept (each distinct one once), and keeps the
newest ``size`` in an LRU map. It is speed machinery: the wrapped featuriser stays the reference, and a kept
panorama gets the features that featuriser gave it when it was first seen (in another batch, so equal to float
rounding, not always to the bit).
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict

import torch

from etp_rl.perception.base import PanoramaViews, ViewFeaturizer
from etp_rl.sim.base import Simulator

__all__ = ["CachedFeaturizer", "panorama_key"]


def panorama_key(rgb: torch.Tensor, depth: torch.Tensor) -> bytes:
    """SHA-256 digest of one panorama's bytes: ``rgb [12,3,H,W]`` uint8 and ``depth [12,1,H,W]`` float32
    (SHA-256 rather than BLAKE2b: CPUs with SHA extensions hash 64² panoramas 1.5x faster with it)."""
    h = hashlib.sha256()
    h.update(rgb.contiguous().numpy())
    h.update(depth.contiguous().numpy())
    return h.digest()


class CachedFeaturizer:
    """``inner`` with an LRU map ``panorama digest -> (rgb_feats [12,Fr], depth_feats [12,Fd])`` of ``size``.

    ``hits`` counts the panoramas served from the map, ``encoded`` those sent to ``inner`` (a panorama repeated
    within one batch is encoded once and counted once).
    """

    needs_views = True

    def __init__(self, inner: ViewFeaturizer, size: int) -> None:
        if size < 1:
            raise ValueError(f"env.perception.feature_cache={size} must be >= 1 panoramas (0 turns the cache off)")
        if not getattr(inner, "needs_views", False):
            raise ValueError(f"{type(inner).__name__} does not read rendered views, so there is no panorama to "
                             "key its features by; set env.perception.feature_cache=0")
        self.inner, self.size = inner, size
        self.rgb_dim, self.depth_dim = inner.rgb_dim, inner.depth_dim
        self._kept: OrderedDict[bytes, tuple[torch.Tensor, torch.Tensor]] = OrderedDict()
        self.hits = self.encoded = 0

    def __len__(self) -> int:
        return len(self._kept)

    @property
    def hit_rate(self) -> float:
        """Share of the panoramas asked for that were not encoded again (repeats in a batch count as hits)."""
        asked = self.hits + self.encoded
        return self.hits / asked if asked else 0.0

    @torch.inference_mode()
    def __call__(
        self, sim: Simulator | None, idx: torch.Tensor, views: PanoramaViews | None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        if views is None:
            raise ValueError("CachedFeaturizer needs rendered views (the backend returned none)")
        keys = [panorama_key(views.rgb[i], views.depth[i]) for i in range(views.rgb.shape[0])]
        new: dict[bytes, int] = {}  # digest -> its first panorama in this batch, for those not kept
        for i, key in enumerate(keys):
            if key in self._kept:
                self._kept.move_to_end(key)
            elif key not in new:
                new[key] = i
        if new:
            first = torch.tensor(list(new.values()), dtype=torch.long)
            rf, df = self.inner(sim, idx[first], PanoramaViews(views.rgb[first], views.depth[first]))
            for j, key in enumerate(new):
                self._kept[key] = (rf[j].clone(), df[j].clone())
        self.encoded += len(new)
        self.hits += len(keys) - len(new)
        rgb = torch.stack([self._kept[key][0] for key in keys])
        depth = torch.stack([self._kept[key][1] for key in keys])
        while len(self._kept) > self.size:  # after the batch is read, so that size < its distinct panoramas works
            self._kept.popitem(last=False)
        return rgb, depth
