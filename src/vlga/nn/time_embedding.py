"""Sinusoidal embedding of the flow-matching time t ∈ [0, 1] over log-spaced periods (pi0 / UniDriveVLA)."""

from __future__ import annotations

import math

import torch
from torch import Tensor


def time_frequencies(dim: int, min_period: float, max_period: float, device: torch.device) -> Tensor:
    """(dim/2,) float64 angular frequencies 2π / period, periods log-spaced from min_period to max_period;
    independent of t, so a sampler computes them once for all its steps."""
    if dim % 2:
        raise ValueError(f"time embedding dimension {dim} must be even")
    fraction = torch.linspace(0.0, 1.0, dim // 2, dtype=torch.float64, device=device)
    period = min_period * (max_period / min_period) ** fraction
    return 2 * math.pi / period


def embed_time(t: Tensor, frequencies: Tensor) -> Tensor:
    """t (B,), frequencies (F,) from :func:`time_frequencies` -> (B, 2F) float32 [sin, cos] of t·frequency."""
    angle = t.double()[:, None] * frequencies[None, :]
    return torch.cat([angle.sin(), angle.cos()], dim=-1).float()


def sinusoidal_time_embedding(t: Tensor, dim: int, min_period: float, max_period: float) -> Tensor:
    """t (B,) -> (B, dim): [sin, cos] of 2π·t / period for dim/2 periods from min_period to max_period."""
    return embed_time(t, time_frequencies(dim, min_period, max_period, t.device))
