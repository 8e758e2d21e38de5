"""The networks: preprocessing + backbone + a 1024-wide neck + the head's last layer.

The paper replaces AlexNet's last layer with a "1024xK" fully connected layer, which needs a
1024-wide input. depthnav keeps AlexNet's pretrained fc6 and fc7 (4096 wide) in the backbone and
adds a new neck, dropout + Linear(4096, 1024) + ReLU, before the head's Linear(1024, K):
K = 1 (regression), 51 (best angle) or 102 reshaped to (51, 2) (collision-free; index 1 of the
last dimension is "free"). The head emits logits; no ReLU is applied to them (a ReLU before a
softmax would clip every negative logit to the same value). With a frozen backbone, only the
neck and head train, on cached fc7 features.

The compact network takes the 140x120 image at its own resolution: three strided convolutions
(8x8 stride 4, then two 3x3 stride 2, with batch norm), pooling to a 2x8 grid (keeping the
horizontal position, which is what angles depend on), then the same neck and head. On these
2-core machines it trains at about 800 images/s and runs in about 1 ms per image.
``compact_small`` is the same network with half the channels (16, 32, 64).
"""

from __future__ import annotations

import torch
from torch import nn
from torchvision.models import alexnet

from depthnav.learn.preprocess import Preprocess



def head_width(head: str, n_angles: int) -> int:
    """Outputs of the head's last layer."""
    return {"regression": 1, "best_angle": n_angles, "collision_free": 2 * n_angles}[head]


class AlexNetBackbone(nn.Module):
    """torchvision AlexNet up to fc7 + ReLU: (B, 3, 227, 227) -> (B, 4096); its two classifier
    dropouts take ``dropout`` (torchvision's and the config's default: 0.5)."""

    out_features = 4096

    def __init__(self, state: dict[str, torch.Tensor] | None, dropout: float = 0.5) -> None:
        super().__init__()
        net = alexnet(weights=None, dropout=dropout)
        if state is not None:
            net.load_state_dict(state)
        self.features, self.avgpool = net.features, net.avgpool
        self.fc = nn.Sequential(*list(net.classifier.children())[:6])  # drop fc8

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc(torch.flatten(self.avgpool(self.features(x)), 1))


class CompactBackbone(nn.Module):
    """A small CNN for (B, 1, 120, 140) input: -> (B, c3 * rows * cols) for ``channels`` (c1, c2,
    c3) and pooling ``grid`` (rows, cols); the defaults are the compact network's (B, 128 * 2 * 8)."""

    def __init__(self, channels: tuple[int, int, int] = (32, 64, 128), grid: tuple[int, int] = (2, 8)) -> None:
        super().__init__()

        def block(cin: int, cout: int, kernel: int, stride: int, pad: int) -> list[nn.Module]:
            return [nn.Conv2d(cin, cout, kernel, stride=stride, padding=pad, bias=False),
                    nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]

        c1, c2, c3 = channels
        self.out_features = c3 * grid[0] * grid[1]
        self.net = nn.Sequential(*block(1, c1, 8, 4, 2), *block(c1, c2, 3, 2, 1), *block(c2, c3, 3, 2, 1),
                                 nn.AdaptiveAvgPool2d(grid), nn.Flatten())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


COMPACT_CHANNELS: dict[str, tuple[int, int, int]] = {"compact": (32, 64, 128), "compact_small": (16, 32, 64)}
"""Convolution widths of the compact-family architectures. ``compact_small`` has half the
channels (a quarter of the convolution work, half the neck's input): about 0.2 ms per batch-1
call on one thread through ONNX Runtime instead of 0.5 ms (see :mod:`depthnav.deploy.fused`)."""


class DepthNavNet(nn.Module):
    """Raw depth (B, H, W) metres -> head logits: (B,) | (B, A) | (B, A, 2)."""

    def __init__(self, arch: str, head: str, n_angles: int, preprocess: Preprocess,
                 neck_width: int, dropout: float, state: dict[str, torch.Tensor] | None) -> None:
        super().__init__()
        self.arch, self.head_name, self.n_angles = arch, head, n_angles
        self.preprocess = preprocess
        self.backbone: nn.Module = (AlexNetBackbone(state, dropout) if arch == "alexnet"
                                    else CompactBackbone(COMPACT_CHANNELS[arch]))
        width = self.backbone.out_features
        self.neck = nn.Sequential(nn.Dropout(dropout), nn.Linear(width, neck_width), nn.ReLU(inplace=True))
        self.head = nn.Sequential(nn.Dropout(dropout), nn.Linear(neck_width, head_width(head, n_angles)))

    def features(self, depth: torch.Tensor) -> torch.Tensor:
        """Backbone features of raw depth: (B, F)."""
        return self.backbone(self.preprocess(depth))

    def from_features(self, features: torch.Tensor) -> torch.Tensor:
        """Head logits from backbone features."""
        out = self.head(self.neck(features))
        if self.head_name == "regression":
            return out[:, 0]
        if self.head_name == "collision_free":
            return out.view(-1, self.n_angles, 2)
        return out

    def forward(self, depth: torch.Tensor) -> torch.Tensor:
        return self.from_features(self.features(depth))


def scores(logits: torch.Tensor, head: str) -> torch.Tensor:
    """The head's output activation: (B,) angle for regression, (B, A) softmax for best angle,
    (B, A) probability of 'free' for collision-free."""
    if head == "regression":
        return logits
    if head == "collision_free":
        return torch.softmax(logits.float(), dim=-1)[..., 1]
    return torch.softmax(logits.float(), dim=-1)


def loss_fn(logits: torch.Tensor, target: torch.Tensor, head: str) -> torch.Tensor:
    """L2 for regression, cross entropy for best angle, and cross entropy averaged over the 51
    independent binary problems for collision-free."""
    if head == "regression":
        return nn.functional.mse_loss(logits.float(), target.float())
    if head == "collision_free":
        return nn.functional.cross_entropy(logits.float().reshape(-1, 2), target.reshape(-1))
    return nn.functional.cross_entropy(logits.float(), target)
