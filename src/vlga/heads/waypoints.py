"""Waypoints -> per-step displacements (the action targets): Δ_k = w_k − w_{k−1}, w_0 the origin (ego now)."""

from __future__ import annotations

import torch
from torch import Tensor


def waypoints_to_deltas(waypoints: Tensor) -> Tensor:
    """waypoints (B, S, 2) m -> deltas (B, S, 2) m, the first from the origin."""
    return torch.diff(waypoints, dim=1, prepend=torch.zeros_like(waypoints[:, :1]))

