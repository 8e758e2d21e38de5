"""The inference graph of a compact-family network, fused for batch-1 latency.

:class:`FusedNet` computes what :class:`depthnav.deploy.wrapper.DeployedModel` computes (raw
depth in metres, NaN allowed -> the head's scores) with fewer and cheaper operations, so an
exported ONNX graph of the compact network has 18 nodes instead of 29, and no gathers:

- NaN and infinities become ``fill`` with one test (``|x| < inf``) instead of nan_to_num's three;
- each convolution's batch norm is folded into its weights and bias (eval statistics);
- the adaptive pooling becomes a plain average pool when its windows are uniform (8x9 -> 2x8 is
  a 4x2 window at stride 4x1), which every runtime runs natively;
- dropout (identity in eval) is dropped;
- the collision-free head's two-way softmax, p(free) = e^l1 / (e^l0 + e^l1), becomes a sigmoid
  of one linear layer whose rows are the differences of the two logits' rows: half the head.

The outputs agree with the unfused model's to rounding (about 1e-7 on probabilities); export
checks 1e-5 on held-out images. AlexNet keeps its unfused graph (its cost is the network).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from depthnav.learn.model import CompactBackbone, DepthNavNet


def fusable(net: DepthNavNet) -> bool:
    """Whether ``net`` has a compact-family backbone (convolution, batch norm, ReLU blocks)."""
    return isinstance(net.backbone, CompactBackbone)


def fold_batch_norm(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> nn.Conv2d:
    """One convolution computing ``bn(conv(x))`` with ``bn``'s running (eval) statistics."""
    scale = bn.weight.detach() / torch.sqrt(bn.running_var + bn.eps)
    fused = nn.Conv2d(conv.in_channels, conv.out_channels, conv.kernel_size, stride=conv.stride,
                      padding=conv.padding, bias=True)
    bias = conv.bias.detach() if conv.bias is not None else torch.zeros_like(scale)
    with torch.no_grad():
        fused.weight.copy_(conv.weight.detach() * scale[:, None, None, None])
        fused.bias.copy_(bn.bias.detach() + (bias - bn.running_mean) * scale)
    return fused


def adaptive_windows(size: int, out: int) -> list[tuple[int, int]]:
    """The [start, end) input windows of adaptive average pooling from ``size`` to ``out`` cells."""
    return [(i * size // out, math.ceil((i + 1) * size / out)) for i in range(out)]


def uniform_pool(size: int, out: int) -> tuple[int, int] | None:
    """(kernel, stride) of the plain average pool with the same windows as adaptive pooling from
    ``size`` to ``out``, or None when the windows are not evenly spaced and equally long."""
    windows = adaptive_windows(size, out)
    kernel = windows[0][1] - windows[0][0]
    stride = windows[1][0] - windows[0][0] if out > 1 else kernel
    if all(e - s == kernel and s == i * stride for i, (s, e) in enumerate(windows)):
        return kernel, stride
    return None


def fused_pool(size: tuple[int, int], grid: tuple[int, int]) -> nn.Module:
    """The cheapest module equal to ``nn.AdaptiveAvgPool2d(grid)`` on (B, C, *size) input."""
    rows, cols = uniform_pool(size[0], grid[0]), uniform_pool(size[1], grid[1])
    if rows is None or cols is None:
        return nn.AdaptiveAvgPool2d(grid)
    return nn.AvgPool2d((rows[0], cols[0]), stride=(rows[1], cols[1]))


class FusedNet(nn.Module):
    """Raw depth (B, H, W) metres, NaN allowed -> the head's scores, as DeployedModel: (B, A)
    probability of free (collision-free), (B, A) softmax (best angle) or (B,) radians (regression)."""

    def __init__(self, net: DepthNavNet) -> None:
        super().__init__()
        assert fusable(net), "FusedNet needs a compact-family network"
        pre = net.preprocess
        self.fill = float(pre.fill)
        self.register_buffer("mean", pre.mean.detach().clone())
        self.register_buffer("std", pre.std.detach().clone())
        layers = list(net.backbone.net)
        convs: list[nn.Module] = []
        for conv, bn in zip(layers[:-2:3], layers[1:-2:3]):
            assert isinstance(conv, nn.Conv2d) and isinstance(bn, nn.BatchNorm2d)
            convs += [fold_batch_norm(conv, bn), nn.ReLU()]
        self.convs = nn.Sequential(*convs)
        with torch.no_grad():
            size = self.convs(torch.zeros(1, 1, pre.height, pre.width)).shape[2:]
        pool = layers[-2]
        assert isinstance(pool, nn.AdaptiveAvgPool2d)
        self.pool = fused_pool((int(size[0]), int(size[1])), tuple(pool.output_size))  # type: ignore[arg-type]
        self.neck = _only_linear(net.neck)
        self.head_name = net.head_name
        last = _only_linear(net.head)
        if self.head_name == "collision_free":  # rows alternate (blocked, free) per angle
            w, b = last.weight.detach(), last.bias.detach()
            last = nn.Linear(last.in_features, last.out_features // 2)
            with torch.no_grad():
                last.weight.copy_(w[1::2] - w[0::2])
                last.bias.copy_(b[1::2] - b[0::2])
        self.head = last
        self.eval()

    def forward(self, depth: torch.Tensor) -> torch.Tensor:
        x = depth.unsqueeze(1) if depth.dim() == 3 else depth
        x = torch.where(torch.abs(x) < math.inf, x, self.fill)  # NaN and +-inf fail the test
        x = (x - self.mean) / self.std
        x = torch.flatten(self.pool(self.convs(x)), 1)
        out = self.head(torch.relu(self.neck(x)))
        if self.head_name == "collision_free":
            return torch.sigmoid(out)
        if self.head_name == "regression":
            return out[:, 0]
        return torch.softmax(out, dim=-1)


def _only_linear(block: nn.Module) -> nn.Linear:
    linears = [m for m in block.modules() if isinstance(m, nn.Linear)]
    assert len(linears) == 1, block
    return linears[0]
