"""3-D key points of an anchor, where deformable aggregation samples the camera features (Sparse4D)."""

from __future__ import annotations

import torch
from einops import rearrange
from torch import Tensor, nn

from vlga.upstream.unidrivevla.anchors import COS, SIN, H, W, X, Z


class BoxKeyPoints(nn.Module):
    """Fixed box-relative points (fractions of the box extent) plus learned ones in ±0.5 of it, rotated by the
    anchor's yaw and moved to its centre."""

    def __init__(self, embed_dims: int, fixed: list[list[float]], num_learnable: int):
        super().__init__()
        self.register_buffer("fix_scale", torch.tensor(fixed, dtype=torch.float32))
        self.num_learnable = num_learnable
        self.num_points = len(fixed) + num_learnable
        self.learnable_fc = nn.Linear(embed_dims, 3 * num_learnable) if num_learnable else None

    def forward(self, anchor: Tensor, feature: Tensor) -> Tensor:
        """anchor (B, N, 11), feature (B, N, E) -> key points (B, N, K, 3), LIDAR_TOP metres."""
        # The size clamp (0.6 – 33 m) keeps exp() finite for anchors a refinement pushed far off.
        size = anchor[..., None, W:H + 1].clamp(-0.5, 3.5).exp()
        points = self.fix_scale * size
        if self.learnable_fc is not None:
            learned = rearrange(self.learnable_fc(feature), "b n (k three) -> b n k three", three=3)
            points = torch.cat([points, (learned.sigmoid() - 0.5) * size], dim=-2)
        cos, sin = anchor[..., COS, None], anchor[..., SIN, None]
        x, y, z = points.unbind(-1)
        rotated = torch.stack([cos * x - sin * y, sin * x + cos * y, z], dim=-1)
        return rotated + anchor[..., None, X:Z + 1]


class PointKeyPoints(nn.Module):
    """Per polyline point: learned (x, y) offsets at several heights above the ground plane."""

    def __init__(self, embed_dims: int, num_samples: int, heights_m: list[float], num_learnable: int,
                 ground_height_m: float):
        super().__init__()
        self.num_samples, self.num_learnable = num_samples, num_learnable
        self.register_buffer("heights", torch.tensor(heights_m, dtype=torch.float32), persistent=False)
        self.ground_height_m = ground_height_m
        self.num_points = num_samples * len(heights_m) * num_learnable
        self.learnable_fc = nn.Linear(embed_dims, 2 * self.num_points)

    def forward(self, anchor: Tensor, feature: Tensor) -> Tensor:
        """anchor (B, N, 2·S), feature (B, N, E) -> key points (B, N, S·F·K, 3) for F heights, K learned."""
        base = rearrange(anchor, "b n (s two) -> b n s 1 1 two", two=2)
        offset = rearrange(self.learnable_fc(feature), "b n (s f k two) -> b n s f k two", s=self.num_samples,
                           f=len(self.heights), two=2)
        xy = offset + base
        z = self.ground_height_m + self.heights[:, None].expand(xy.shape[:-1])
        return rearrange(torch.cat([xy, z[..., None]], dim=-1), "b n s f k c -> b n (s f k) c")
