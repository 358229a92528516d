"""Coarse BEV occupancy from a square grid of occupancy queries, and its loss against UniAD's 200×200 grid."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from einops import rearrange
from torch import Tensor, nn

IGNORE = 255


class OccupancyHead(nn.Module):
    """Query (i, j) of an n×n grid (row ← y, col ← x, as the GT) predicts an r×r block of cells."""

    def __init__(self, hidden_size: int, num_queries: int, cells_per_query: int):
        super().__init__()
        self.side = math.isqrt(num_queries)
        if self.side * self.side != num_queries:
            raise ValueError(f"occupancy head: {num_queries} occupancy queries are not a perfect square")
        self.cells = cells_per_query
        self.proj = nn.Linear(hidden_size, cells_per_query * cells_per_query)

    @property
    def grid_size(self) -> int:
        return self.side * self.cells

    def forward(self, queries: Tensor) -> Tensor:
        """queries (B, n·n, D) -> logits (B, n·r, n·r)."""
        return rearrange(self.proj(queries), "b (h w) (rh rw) -> b (h rh) (w rw)", h=self.side, rh=self.cells)


def coarse_occupancy(occupancy: Tensor, grid_size: int) -> tuple[Tensor, Tensor]:
    """occupancy (B, S, S) uint8 {0, 1, 255} -> target (B, G, G) float (any cell occupied) and known mask.

    A coarse cell is unknown if any of its fine cells is 255 (missing frames are 255 throughout).
    """
    s = occupancy.shape[-1]
    if s % grid_size:
        raise ValueError(f"perception: occupancy grid {s} is not divisible by the coarse grid {grid_size}")
    blocks = rearrange(
        occupancy.long(), "b (h kh) (w kw) -> b h w (kh kw)", kh=s // grid_size, kw=s // grid_size
    )
    known = (blocks != IGNORE).all(-1)
    return (blocks == 1).any(-1).float(), known


def occupancy_loss(logits: Tensor, occupancy: Tensor) -> Tensor:
    """logits (B, G, G), occupancy (B, S, S) uint8 -> mean BCE over known coarse cells."""
    target, known = coarse_occupancy(occupancy, logits.shape[-1])
    bce = F.binary_cross_entropy_with_logits(logits.float(), target, reduction="none")
    return torch.where(known, bce, 0.0).sum() / known.sum().clamp(min=1)
