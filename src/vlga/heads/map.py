"""Map polylines from map queries: class logits and P points (x, y) in metres, LIDAR_TOP."""

from __future__ import annotations

from einops import rearrange
from torch import Tensor, nn


class MapHead(nn.Module):
    def __init__(self, hidden_size: int, num_classes: int, num_points: int):
        super().__init__()
        self.num_points = num_points
        self.classifier = nn.Linear(hidden_size, num_classes)
        self.points = nn.Sequential(
            nn.Linear(hidden_size, hidden_size), nn.SiLU(), nn.Linear(hidden_size, 2 * num_points)
        )

    def forward(self, queries: Tensor) -> tuple[Tensor, Tensor]:
        """queries (B, Q, D) -> class logits (B, Q, C), points (B, Q, P, 2) metres."""
        points = rearrange(self.points(queries), "b q (p two) -> b q p two", two=2)
        return self.classifier(queries), points
