"""The ego instance's initial feature: a small CNN over the front camera's last feature level (UniDriveVLA)."""

from __future__ import annotations

from torch import Tensor, nn


class EgoFeatureEncoder(nn.Module):
    """front-view map (B, E, h, w) -> (B, 1, E): conv, BN, stride-2 conv, BN, ReLU, mean over the map.

    UniDriveVLA averages with a fixed kernel of half the 544×960 feature map, i.e. over the whole map; the mean
    is the same there and works at any image size."""

    def __init__(self, embed_dims: int):
        super().__init__()
        self.layers = nn.Sequential(
            nn.Conv2d(embed_dims, embed_dims, 3, stride=1, padding=1, bias=False), nn.BatchNorm2d(embed_dims),
            nn.Conv2d(embed_dims, embed_dims, 3, stride=2, padding=1, bias=False), nn.BatchNorm2d(embed_dims),
            nn.ReLU())

    def forward(self, front: Tensor) -> Tensor:
        return self.layers(front).mean(dim=(-2, -1))[:, None]
