"""Reference planners the trained policy must beat."""

from __future__ import annotations

import torch
from torch import Tensor

from vlga.conventions.horizon import NUM_FUTURE_STEPS, STEP_S


def constant_velocity_plan(ego_velocity: Tensor, steps: int = NUM_FUTURE_STEPS, dt: float = STEP_S) -> Tensor:
    """ego_velocity (B, 2) m/s, LIDAR_TOP -> waypoints (B, steps, 2) m at dt, 2dt, ... s from the origin."""
    if ego_velocity.ndim != 2 or ego_velocity.shape[-1] != 2:
        raise ValueError(f"ego_velocity must be (B, 2), got {tuple(ego_velocity.shape)}")
    times_s = dt * torch.arange(1, steps + 1, dtype=ego_velocity.dtype, device=ego_velocity.device)
    return ego_velocity[:, None, :] * times_s[None, :, None]
