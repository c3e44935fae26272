"""The fused EfficientNet-Lite0 (batch norm folded, native padding) computes the package's eager model."""

from __future__ import annotations

import pytest
import torch

from etp_rl.perception import EfficientNetLite0Encoder, PanoramaViews, make_featurizer
from etp_rl.perception.efficientnet_fused import FusedEfficientNetFeatures


@pytest.fixture(scope="module")
def encoder() -> EfficientNetLite0Encoder:
    return EfficientNetLite0Encoder(input_size=64)  # fused by default; .net is the package's eager model


@pytest.mark.parametrize("side", [64, 65, 97])
def test_fused_equals_the_eager_network(encoder: EfficientNetLite0Encoder, side: int) -> None:
    # The padding is the package's, fixed for 224² (stride 2: asymmetric, an explicit pad; stride 1: symmetric,
    # inside the convolution); 65 and 97 take it through odd sides, where the output side is not side / 32.
    x = torch.randn(3, 3, side, side, generator=torch.Generator().manual_seed(side))
    fused, padded = FusedEfficientNetFeatures(encoder.net), FusedEfficientNetFeatures(encoder.net, edge_strips=False)
    with torch.inference_mode():
        ref = encoder.net.extract_features(x)
        out = fused(x)
        torch.testing.assert_close(padded(x), ref, atol=2e-4, rtol=1e-4)  # stride 2 through one F.pad
    assert out.shape == ref.shape
    assert ref.abs().max() > 1.0  # a live network, not all zeros
    torch.testing.assert_close(out, ref, atol=2e-4, rtol=1e-4)


def test_fused_encoder_output_matches_unfused_and_is_the_default() -> None:
    rgb = torch.randint(0, 256, (4, 3, 64, 64), dtype=torch.uint8, generator=torch.Generator().manual_seed(0))
    fused = EfficientNetLite0Encoder(input_size=64)
    plain = EfficientNetLite0Encoder(input_size=64, fused=False)
    assert isinstance(fused.fused, FusedEfficientNetFeatures) and plain.fused is None
    torch.testing.assert_close(fused(rgb), plain(rgb), atol=1e-4, rtol=1e-4)
    resized = EfficientNetLite0Encoder(input_size=96), EfficientNetLite0Encoder(input_size=96, fused=False)
    torch.testing.assert_close(resized[0](rgb), resized[1](rgb), atol=1e-4, rtol=1e-4)  # resize, then normalise
    fast = EfficientNetLite0Encoder(input_size=64, bf16=True, channels_last=True)
    assert next(fast.fused.parameters()).dtype == torch.bfloat16
    assert torch.nn.functional.cosine_similarity(fast(rgb), plain(rgb), dim=-1).min() > 0.97


def test_batch_norm_and_the_input_std_are_folded(encoder: EfficientNetLite0Encoder) -> None:
    bn, conv = encoder.net._bn0, encoder.net._conv_stem
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    fused = FusedEfficientNetFeatures(encoder.net)
    torch.testing.assert_close(fused.stem.weight, conv.weight * scale.view(-1, 1, 1, 1))
    torch.testing.assert_close(fused.stem.bias, bn.bias - bn.running_mean * scale)
    assert not any(p.requires_grad for p in fused.parameters())
    # the encoder's copy also divides by 255 * std per input channel: it is fed rgb - 255 * mean
    std255 = 255.0 * encoder.std.view(1, 3, 1, 1)
    torch.testing.assert_close(encoder.fused.stem.weight, fused.stem.weight / std255)


def test_featurizer_chunks_views_and_rejects_a_bad_chunk() -> None:
    g = torch.Generator().manual_seed(1)
    pv = PanoramaViews(torch.randint(0, 256, (1, 12, 3, 64, 64), dtype=torch.uint8, generator=g),
                       torch.rand(1, 12, 1, 64, 64, generator=g) * 10)
    kw = dict(rgb_dim=None, efficientnet_input_size=64)
    one = make_featurizer("efficientnet_lite0", chunk=12, **kw)(None, torch.arange(1), pv)
    five = make_featurizer("efficientnet_lite0", chunk=5, **kw)(None, torch.arange(1), pv)
    torch.testing.assert_close(five[0], one[0], atol=1e-4, rtol=1e-4)  # chunking changes nothing
    with pytest.raises(ValueError, match="chunk"):
        make_featurizer("fast", chunk=0)


@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_onednn_relu6_equals_conv_then_clamp(encoder: EfficientNetLite0Encoder, dtype: torch.dtype) -> None:
    onednn = FusedEfficientNetFeatures(encoder.net).to(dtype, memory_format=torch.channels_last)
    plain = FusedEfficientNetFeatures(encoder.net, onednn_relu6=False).to(dtype, memory_format=torch.channels_last)
    if not onednn.stem.onednn_relu6:
        pytest.skip("this torch has no oneDNN conv + hardtanh op")
    assert not plain.stem.onednn_relu6
    x = torch.randn(2, 3, 64, 64, generator=torch.Generator().manual_seed(3)).to(dtype, memory_format=torch.channels_last)
    torch.testing.assert_close(onednn(x), plain(x), atol=2e-4 if dtype == torch.float32 else 0.1, rtol=1e-3)
