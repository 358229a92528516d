"""3D agent boxes from agent queries: class logits and a 9-d box (x, y, z, w, l, h, yaw, vx, vy) LIDAR_TOP."""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

BOX_DIM = 9
YAW_INDEX = 6


def box_residual(pred: Tensor, gt: Tensor) -> Tensor:
    """|pred − gt| per box dimension (..., 9), the yaw difference wrapped to [0, π] (±π is one heading)."""
    diff = (pred - gt).abs()
    yaw = torch.remainder(diff[..., YAW_INDEX], 2 * math.pi)
    return torch.cat(
        [diff[..., :YAW_INDEX], torch.minimum(yaw, 2 * math.pi - yaw)[..., None], diff[..., YAW_INDEX + 1 :]],
        dim=-1,
    )


class DetectionHead(nn.Module):
    def __init__(self, hidden_size: int, num_classes: int):
        super().__init__()
        self.classifier = nn.Linear(hidden_size, num_classes)
        self.box = nn.Sequential(
            nn.Linear(hidden_size, hidden_size), nn.SiLU(), nn.Linear(hidden_size, BOX_DIM)
        )

    def forward(self, queries: Tensor) -> tuple[Tensor, Tensor]:
        """queries (B, Q, D) -> class logits (B, Q, C), boxes (B, Q, 9) metres / rad / m/s."""
        return self.classifier(queries), self.box(queries)
