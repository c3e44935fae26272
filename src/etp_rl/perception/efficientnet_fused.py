"""An inference-only EfficientNet-Lite feature extractor with batch norm folded into the convolutions.

The reference is ``efficientnet_lite_pytorch.EfficientNet.extract_features`` (the package's eager model, used by
``EfficientNetLite0Encoder`` when ``fused=False``). This module computes the same function, cheaper on a CPU:

- each convolution's batch norm (eval statistics) is folded into its weight and a bias;
- a convolution whose zero padding is symmetric (every stride-1 one) pads inside the convolution instead of
  through a separate ``F.pad`` copy; the stride-2 ones keep their asymmetric padding as an explicit pad;
- ReLU6 runs in place, or, on a CPU, inside the convolution: oneDNN's conv + hardtanh kernel (the private op
  that ``torch.compile`` emits for this pattern; ``onednn_relu6=False`` or a torch without it falls back to
  conv then ``clamp_``, the same values).

Equality with the reference (fp32, within float rounding): ``tests/perception/test_efficientnet_fused.py``;
speed: ``benchmarks/bench_rgb_encoder.py``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["FusedEfficientNetFeatures"]

try:  # oneDNN convolution with a fused element-wise post-op (CPU builds with mkldnn)
    _CONV_POINTWISE = torch.ops.mkldnn._convolution_pointwise
except (AttributeError, RuntimeError):
    _CONV_POINTWISE = None


class _FusedConv(nn.Module):
    """conv (+ folded BN) with the reference conv's zero padding; optional in-place ReLU6."""

    def __init__(self, conv: nn.Conv2d, bn: nn.BatchNorm2d, relu6: bool, onednn_relu6: bool = True) -> None:
        super().__init__()
        self.onednn_relu6 = relu6 and onednn_relu6 and _CONV_POINTWISE is not None
        scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)  # [C_out]
        bias = bn.bias - bn.running_mean * scale
        if conv.bias is not None:
            bias = bias + conv.bias * scale
        self.weight = nn.Parameter((conv.weight * scale.view(-1, 1, 1, 1)).detach().clone(), requires_grad=False)
        self.bias = nn.Parameter(bias.detach().clone(), requires_grad=False)
        self.stride, self.groups, self.relu6 = tuple(conv.stride), conv.groups, relu6
        if tuple(conv.dilation) != (1, 1) or tuple(conv.padding) != (0, 0):
            raise ValueError("FusedEfficientNetFeatures expects the package's padding-free, undilated convolutions")
        # The package's Conv2dStaticSamePadding: TensorFlow "same" zeros computed once for its image_size (224),
        # (left, right, top, bottom); more at the end where the total is odd.
        pad = getattr(conv, "static_padding", None)
        if pad is None:
            raise ValueError("FusedEfficientNetFeatures expects Conv2dStaticSamePadding (from_pretrained's model)")
        self.pad = tuple(pad.padding) if isinstance(pad, nn.ZeroPad2d) else (0, 0, 0, 0)
        left, right, top, bottom = self.pad
        self.symmetric = (top, left) if left == right and top == bottom else None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        padding = self.symmetric  # the convolution's own padding: no padded copy of x
        if padding is None:
            x, padding = F.pad(x, self.pad), (0, 0)
        if self.onednn_relu6 and x.device.type == "cpu":
            return _CONV_POINTWISE(x, self.weight, self.bias, padding, self.stride, (1, 1), self.groups, "hardtanh",
                                   [0.0, 6.0], "")
        x = F.conv2d(x, self.weight, self.bias, self.stride, padding, 1, self.groups)
        return x.clamp_(0.0, 6.0) if self.relu6 else x


class _FusedBlock(nn.Module):
    """MBConv without squeeze-excitation (the Lite variants have none): expand, depthwise, project, skip."""

    def __init__(self, block: nn.Module, onednn_relu6: bool) -> None:
        super().__init__()
        a = block._block_args
        if getattr(block, "has_se", False):
            raise ValueError("FusedEfficientNetFeatures supports the Lite variants (no squeeze-excitation)")
        self.expand = _FusedConv(block._expand_conv, block._bn0, True, onednn_relu6) if a.expand_ratio != 1 else None
        self.depthwise = _FusedConv(block._depthwise_conv, block._bn1, True, onednn_relu6)
        self.project = _FusedConv(block._project_conv, block._bn2, False)
        self.skip = bool(a.id_skip and a.stride == 1 and a.input_filters == a.output_filters)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.expand(x) if self.expand is not None else x
        y = self.project(self.depthwise(y))
        return y.add_(x) if self.skip else y


class FusedEfficientNetFeatures(nn.Module):
    """``net.extract_features`` of a Lite ``efficientnet_lite_pytorch.EfficientNet`` (eval statistics):
    [V,3,H,W] -> [V,1280,h,w] (h = H/32 when H is a multiple of 32; the padding is the reference's, computed for
    its image_size). Build it from the fp32 model, then cast it (``.to(torch.bfloat16)``) if wanted.
    ``onednn_relu6``: fuse ReLU6 into the convolution on a CPU (the same values as conv then clamp)."""

    def __init__(self, net: nn.Module, onednn_relu6: bool = True) -> None:
        super().__init__()
        if not isinstance(net._swish, nn.ReLU6):
            raise ValueError("FusedEfficientNetFeatures supports the Lite variants (ReLU6)")
        with torch.no_grad():
            self.stem = _FusedConv(net._conv_stem, net._bn0, True, onednn_relu6)
            self.blocks = nn.ModuleList(_FusedBlock(b, onednn_relu6) for b in net._blocks)
            self.head = _FusedConv(net._conv_head, net._bn1, True, onednn_relu6)
        self.requires_grad_(False)

    @torch.inference_mode()
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.stem(x)
        for block in self.blocks:
            x = block(x)
        return self.head(x)
