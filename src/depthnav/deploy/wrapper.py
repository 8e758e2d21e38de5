"""The module that is exported: input checks + preprocessing + network + output activation.

Input: raw metric depth exactly as the sensor gives it, float32 metres with NaN allowed, shaped
(B, H, W) or (B, 1, H, W). Output: collision_free -> (B, A) probability that each angle is
collision-free; best_angle -> (B, A) softmax; regression -> (B,) angle in radians.
"""

from __future__ import annotations

import torch
from torch import nn

from depthnav.learn.model import DepthNavNet, scores


class DeployedModel(nn.Module):
    def __init__(self, net: DepthNavNet) -> None:
        super().__init__()
        self.net = net.eval()
        self.head = net.head_name
        self.height = net.preprocess.height
        self.width = net.preprocess.width
        self.expected = f"(B, {self.height}, {self.width}) or (B, 1, {self.height}, {self.width})"

    def forward(self, depth: torch.Tensor) -> torch.Tensor:
        if depth.dtype != torch.float32:
            raise ValueError("depthnav model: depth must be float32 metres, shaped " + self.expected)
        if depth.dim() == 4:
            if depth.size(1) != 1:
                raise ValueError("depthnav model: expected one channel, input shaped " + self.expected)
            depth = depth.squeeze(1)
        if depth.dim() != 3 or depth.size(1) != self.height or depth.size(2) != self.width:
            raise ValueError("depthnav model: expected depth shaped " + self.expected)
        return scores(self.net(depth), self.head)
