"""Sinusoidal embedding of the flow-matching time t ∈ [0, 1] over log-spaced periods (pi0 / UniDriveVLA)."""

from __future__ import annotations

import math

import torch
from torch import Tensor


def sinusoidal_time_embedding(t: Tensor, dim: int, min_period: float, max_period: float) -> Tensor:
    """t (B,) -> (B, dim): [sin, cos] of 2π·t / period for dim/2 periods from min_period to max_period."""
    if dim % 2:
        raise ValueError(f"time embedding dimension {dim} must be even")
    fraction = torch.linspace(0.0, 1.0, dim // 2, dtype=torch.float64, device=t.device)
    period = min_period * (max_period / min_period) ** fraction
    angle = t.double()[:, None] * (2 * math.pi / period)[None, :]
    return torch.cat([angle.sin(), angle.cos()], dim=-1).float()
