"""An inference-only EfficientNet-Lite feature extractor with batch norm folded into the convolutions.

The reference is ``efficientnet_lite_pytorch.EfficientNet.extract_features`` (the package's eager model, used by
``EfficientNetLite0Encoder`` when ``fused=False``). This module computes the same function, cheaper on a CPU:

- each convolution's batch norm (eval statistics) is folded into its weight and a bias;
- a convolution whose zero padding is symmetric (every stride-1 one) pads inside the convolution instead of
  through a separate ``F.pad`` copy; a stride-2 one, whose padding has one more zero at the end, pads the
  symmetric part inside the convolution and computes its last output row and column from thin padded strips
  of the input (``edge_strips=False``: one explicit ``F.pad`` of the whole input, the same values);
- ``fold_input_normalisation`` moves the ImageNet normalisation's division into the stem's weights, so the
  caller only subtracts the mean (zero padding of ``x - mean`` is zero padding of the normalised input);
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

    def __init__(self, conv: nn.Conv2d, bn: nn.BatchNorm2d, relu6: bool, onednn_relu6: bool = True,
                 edge_strips: bool = True) -> None:
        super().__init__()
        self.edge_strips = edge_strips
        self.onednn_relu6 = relu6 and onednn_relu6 and _CONV_POINTWISE is not None
        scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)  # [C_out]
        bias = bn.bias - bn.running_mean * scale
        if conv.bias is not None:
            bias = bias + conv.bias * scale
        self.weight = nn.Parameter((conv.weight * scale.view(-1, 1, 1, 1)).detach().clone(), requires_grad=False)
        self.bias = nn.Parameter(bias.detach().clone(), requires_grad=False)
        self.stride, self.groups, self.relu6 = tuple(conv.stride), conv.groups, relu6
        self.k = tuple(conv.weight.shape[-2:])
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

    def _conv(self, x: torch.Tensor, padding: tuple[int, int]) -> torch.Tensor:
        """conv + bias (+ ReLU6) with ``padding`` (top/bottom, left/right) zeros inside the convolution."""
        if self.onednn_relu6 and x.device.type == "cpu":
            return _CONV_POINTWISE(x, self.weight, self.bias, padding, self.stride, (1, 1), self.groups, "hardtanh",
                                   [0.0, 6.0], "")
        x = F.conv2d(x, self.weight, self.bias, self.stride, padding, 1, self.groups)
        return x.clamp_(0.0, 6.0) if self.relu6 else x

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.symmetric is not None:
            return self._conv(x, self.symmetric)
        left, right, top, bottom = self.pad
        (kh, kw), (sh, sw), (h, w) = self.k, self.stride, x.shape[-2:]
        ho, wo = (h + top + bottom - kh) // sh + 1, (w + left + right - kw) // sw + 1
        r0, c0 = sh * (ho - 1) - top, sw * (wo - 1) - left  # first input row / column of the last output one
        if not self.edge_strips or left > right or top > bottom or min(r0, c0) < 0:
            return self._conv(F.pad(x, self.pad), (0, 0))
        y = self._conv(x, (top, left))  # every output but (maybe) the last row and column
        if y.shape[-1] < wo:  # last column, over the rows y has: input columns c0.., zeros after
            y = torch.cat([y, self._conv(F.pad(x[..., c0:], (0, c0 + kw - w)), (top, 0))], -1)
        if y.shape[-2] < ho:  # last row, every column (the corner too)
            y = torch.cat([y, self._conv(F.pad(x[..., r0:, :], (left, right, 0, r0 + kh - h)), (0, 0))], -2)
        return y


class _FusedBlock(nn.Module):
    """MBConv without squeeze-excitation (the Lite variants have none): expand, depthwise, project, skip."""

    def __init__(self, block: nn.Module, onednn_relu6: bool, edge_strips: bool) -> None:
        super().__init__()
        a = block._block_args
        if getattr(block, "has_se", False):
            raise ValueError("FusedEfficientNetFeatures supports the Lite variants (no squeeze-excitation)")
        self.expand = _FusedConv(block._expand_conv, block._bn0, True, onednn_relu6) if a.expand_ratio != 1 else None
        self.depthwise = _FusedConv(block._depthwise_conv, block._bn1, True, onednn_relu6, edge_strips)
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
    ``onednn_relu6``: fuse ReLU6 into the convolution on a CPU (the same values as conv then clamp).
    ``edge_strips``: stride-2 layers without a padded copy of their input (the same values as ``F.pad``)."""

    def __init__(self, net: nn.Module, onednn_relu6: bool = True, edge_strips: bool = True) -> None:
        super().__init__()
        if not isinstance(net._swish, nn.ReLU6):
            raise ValueError("FusedEfficientNetFeatures supports the Lite variants (ReLU6)")
        with torch.no_grad():
            self.stem = _FusedConv(net._conv_stem, net._bn0, True, onednn_relu6, edge_strips)
            self.blocks = nn.ModuleList(_FusedBlock(b, onednn_relu6, edge_strips) for b in net._blocks)
            self.head = _FusedConv(net._conv_head, net._bn1, True, onednn_relu6)
        self.requires_grad_(False)

    @torch.no_grad()
    def fold_input_normalisation(self, std: torch.Tensor) -> None:
        """Divide the stem's weights by ``std`` [3] per input channel: the network then takes ``x - mean``
        instead of ``(x - mean) / std``. Call it once, before casting to bf16."""
        self.stem.weight.div_(std.to(self.stem.weight).view(1, -1, 1, 1))

    @torch.inference_mode()
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.stem(x)
        for block in self.blocks:
            x = block(x)
        return self.head(x)
