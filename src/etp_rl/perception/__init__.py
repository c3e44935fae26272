"""perception layer (docs/architecture.md §2): frozen per-view encoders and the view-featuriser protocol."""

from __future__ import annotations

from etp_rl.perception.base import PanoramaViews, ViewFeaturizer, render_panorama
from etp_rl.perception.depth_encoder import PooledDepthEncoder
from etp_rl.perception.feature_cache import CachedFeaturizer
from etp_rl.perception.panorama_featurizer import PanoramaFeaturizer, make_featurizer
from etp_rl.perception.rgb_encoders import EfficientNetLite0Encoder, FastRGBEncoder

__all__ = [
    "PanoramaViews", "ViewFeaturizer", "render_panorama", "PooledDepthEncoder", "PanoramaFeaturizer",
    "make_featurizer", "EfficientNetLite0Encoder", "FastRGBEncoder", "CachedFeaturizer",
]
