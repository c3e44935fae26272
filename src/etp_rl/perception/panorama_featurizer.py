"""The image featuriser: frozen RGB + depth encoders applied to all B×12 views in one batch."""

from __future__ import annotations

from typing import Literal

import torch
from torch import nn

from etp_rl.perception.base import PanoramaViews
from etp_rl.perception.depth_encoder import PooledDepthEncoder
from etp_rl.perception.rgb_encoders import EfficientNetLite0Encoder, FastRGBEncoder
from etp_rl.sim.base import Simulator

__all__ = ["PanoramaFeaturizer", "make_featurizer"]


class PanoramaFeaturizer:
    """Encodes a rendered panorama: ``views`` -> ``rgb_feats [K,12,Fr]``, ``depth_feats [K,12,Fd]``.

    ``chunk`` bounds the views sent through the RGB encoder at once (EfficientNet's activations: 96 views at
    64² stay in the CPU caches and run ~1.5x faster than 384; ``benchmarks/bench_rgb_encoder.py --chunks``).
    ``device`` runs the RGB encoder there (``"cuda"``: views go to the GPU, features come back to the CPU);
    the depth encoder, a pooling, stays on the CPU. ``dedupe`` encodes each distinct panorama of a batch once
    and copies its features to the others: the G members of a GRPO group start at one pose and, at a low
    sampling temperature, often walk the same first steps, so a third or more of a group rollout's panoramas
    are repeats. The features are the ones the encoder gives that panorama in a smaller batch.
    """

    needs_views = True

    def __init__(self, rgb_encoder: nn.Module, depth_encoder: nn.Module, chunk: int = 96,
                 device: str | torch.device = "cpu", dedupe: bool = False) -> None:
        if chunk < 1:
            raise ValueError(f"env.perception.chunk={chunk} must be >= 1 (views per RGB-encoder call)")
        self.device = torch.device(device)
        if self.device.type == "cuda" and not torch.cuda.is_available():
            raise ValueError(f"env.perception.device={device!r} but torch sees no CUDA GPU; use 'cpu'")
        self.rgb_encoder = rgb_encoder.eval().to(self.device)
        self.depth_encoder = depth_encoder.eval()
        self.rgb_dim = int(rgb_encoder.out_dim)
        self.depth_dim = int(depth_encoder.out_dim)
        self.chunk = chunk
        self.dedupe = dedupe

    @torch.inference_mode()
    def __call__(
        self, sim: Simulator | None, idx: torch.Tensor, views: PanoramaViews | None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        if views is None:
            raise ValueError("PanoramaFeaturizer needs rendered views (the backend returned none)")
        k, nv = views.rgb.shape[:2]
        rgb, depth, inverse = views.rgb, views.depth, None
        if self.dedupe and k > 1:
            # one row per distinct (rgb, depth) panorama; inverse maps each panorama to its row
            key = torch.cat([rgb.flatten(1).contiguous().view(torch.uint8),
                             depth.flatten(1).contiguous().view(torch.uint8)], 1)
            _, inverse = torch.unique(key, dim=0, return_inverse=True)
            first = torch.full((int(inverse.max()) + 1,), k, dtype=torch.long).scatter_reduce(
                0, inverse, torch.arange(k), "amin")
            rgb, depth = rgb[first], depth[first]
        flat = rgb.flatten(0, 1).to(self.device, non_blocking=True)
        rf = torch.cat([self.rgb_encoder(c) for c in flat.split(self.chunk)], 0).cpu()
        df = self.depth_encoder(depth.flatten(0, 1))
        rf, df = rf.view(rgb.shape[0], nv, -1).float(), df.view(rgb.shape[0], nv, -1).float()
        if inverse is not None:
            rf, df = rf[inverse], df[inverse]
        return rf, df


def make_featurizer(
    rgb_encoder: Literal["fast", "efficientnet_lite0"] = "fast",
    *,
    rgb_dim: int | None = 128,
    efficientnet_input_size: int = 224,
    efficientnet_bf16: bool = False,
    efficientnet_channels_last: bool = False,
    efficientnet_fused: bool = True,
    chunk: int = 96,
    device: str = "cpu",
    dedupe: bool = False,
    depth_grid: int = 4,
    depth_bins: int = 16,
    max_depth_m: float = 10.0,
    seed: int = 0,
) -> PanoramaFeaturizer:
    """Build the image featuriser from config values.

    ``rgb_dim`` None keeps EfficientNet's raw 1280-d features; otherwise a fixed projection to ``rgb_dim``.
    ``device``: where the RGB encoder runs (``cpu``, ``cuda``, ``cuda:N``); ``dedupe``: encode each distinct
    panorama of a batch once (``PanoramaFeaturizer``).
    """
    if rgb_encoder == "fast":
        rgb = FastRGBEncoder(out_dim=rgb_dim or 128, seed=seed)
    elif rgb_encoder == "efficientnet_lite0":
        rgb = EfficientNetLite0Encoder(input_size=efficientnet_input_size, out_dim=rgb_dim, seed=seed,
                                       bf16=efficientnet_bf16, channels_last=efficientnet_channels_last,
                                       fused=efficientnet_fused)
    else:
        raise ValueError(f"unknown rgb_encoder {rgb_encoder!r}; choose 'fast' or 'efficientnet_lite0'")
    depth = PooledDepthEncoder(grid=depth_grid, bins=depth_bins, max_depth_m=max_depth_m)
    return PanoramaFeaturizer(rgb, depth, chunk=chunk, device=device, dedupe=dedupe)
