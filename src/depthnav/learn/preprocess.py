"""Raw metric depth -> network input, as one module that training and export share.

Steps, all inside :class:`Preprocess` so a deployed model cannot drift from training:
1. NaN (no return) and infinities become ``fill`` metres (default 5.0: as far as the range);
2. per-pixel normalisation with the training file's stored mean and std: (x - mean) / std, where
   std is floored at ``min_std`` and never-valid pixels use mean = fill, so they map to 0;
3. bilinear resize to input_size x input_size (AlexNet) or none (compact);
4. copy to the number of input channels (3 for AlexNet's RGB filters).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from depthnav.config import PreprocessConfig
from depthnav.ood import effective_stats


class Preprocess(nn.Module):
    """(B, H, W) or (B, 1, H, W) float32 metres, NaN allowed -> (B, C, S, S) normalised input."""

    def __init__(self, mean: np.ndarray, std: np.ndarray, valid_fraction: np.ndarray,
                 cfg: PreprocessConfig, resize: bool, channels: int) -> None:
        """Args:
            mean, std, valid_fraction: (H, W) the training file's per-pixel stats (metres).
        """
        super().__init__()
        mean_eff, std_eff = effective_stats(mean, std, valid_fraction, cfg.fill, cfg.min_std)
        self.register_buffer("mean", torch.from_numpy(mean_eff)[None, None])
        self.register_buffer("std", torch.from_numpy(std_eff)[None, None])
        self.fill = float(cfg.fill)
        self.size = int(cfg.input_size) if resize else 0
        self.channels = int(channels)
        self.height, self.width = int(mean_eff.shape[0]), int(mean_eff.shape[1])

    def forward(self, depth: torch.Tensor) -> torch.Tensor:
        x = depth.unsqueeze(1) if depth.dim() == 3 else depth
        x = torch.nan_to_num(x.float(), nan=self.fill, posinf=self.fill, neginf=self.fill)
        x = (x - self.mean) / self.std
        if self.size > 0:
            x = F.interpolate(x, size=(self.size, self.size), mode="bilinear", align_corners=False)
        if self.channels > 1:
            x = x.expand(-1, self.channels, -1, -1)
        return x
