"""Waypoints <-> per-step displacements: Δ_k = w_k − w_{k−1} with w_0 the origin (the ego now)."""

from __future__ import annotations

import torch
from torch import Tensor


def waypoints_to_deltas(waypoints: Tensor) -> Tensor:
    """waypoints (B, S, 2) m -> deltas (B, S, 2) m, the first from the origin."""
    return torch.diff(waypoints, dim=1, prepend=torch.zeros_like(waypoints[:, :1]))


def deltas_to_waypoints(deltas: Tensor) -> Tensor:
    """deltas (B, S, 2) m -> waypoints (B, S, 2) m by cumulative sum from the origin."""
    return deltas.cumsum(dim=1)
