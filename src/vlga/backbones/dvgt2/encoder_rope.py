"""DINOv3's axial 2-D RoPE for the patch grid (eval behaviour: no coordinate shift / jitter / rescale)."""

from __future__ import annotations

import math

import torch
from einops import rearrange, repeat
from torch import Tensor, nn


class AxialRoPE2D(nn.Module):
    """Patch grid (h, w) -> sin, cos each (h*w, head_dim); rows, columns drive head_dim/4 frequencies each."""

    def __init__(self, head_dim: int, base: float):
        super().__init__()
        if head_dim % 4:
            raise ValueError(f"AxialRoPE2D: head_dim must be a multiple of 4, got {head_dim}")
        n = head_dim // 4
        # Persistent because the published checkpoint stores it (rope_embed.periods).
        self.register_buffer("periods", base ** (2 * torch.arange(n, dtype=torch.float32) / (2 * n)))

    def forward(self, h: int, w: int) -> tuple[Tensor, Tensor]:
        periods = self.periods.float()
        # Patch centres normalised per axis to (-1, 1), so the angle range is resolution independent.
        ys = (torch.arange(h, device=periods.device, dtype=torch.float32) + 0.5) / h * 2 - 1
        xs = (torch.arange(w, device=periods.device, dtype=torch.float32) + 0.5) / w * 2 - 1
        coords = torch.stack(torch.meshgrid(ys, xs, indexing="ij"), dim=-1)  # (h, w, 2)
        angles = 2 * math.pi * coords[..., None] / periods  # (h, w, 2, n)
        angles = repeat(rearrange(angles, "h w a n -> (h w) (a n)"), "p d -> p (r d)", r=2)
        return angles.sin(), angles.cos()
