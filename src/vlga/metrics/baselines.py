"""Reference planners the trained policy must beat, scored by the same metric code on the same samples."""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import Tensor

from vlga.conventions.horizon import NUM_FUTURE_STEPS, STEP_S


def constant_velocity_plan(ego_velocity: Tensor, steps: int = NUM_FUTURE_STEPS, dt: float = STEP_S) -> Tensor:
    """ego_velocity (B, 2) m/s, LIDAR_TOP -> waypoints (B, steps, 2) m at dt, 2dt, ... s from the origin."""
    if ego_velocity.ndim != 2 or ego_velocity.shape[-1] != 2:
        raise ValueError(f"ego_velocity must be (B, 2), got {tuple(ego_velocity.shape)}")
    times_s = dt * torch.arange(1, steps + 1, dtype=ego_velocity.dtype, device=ego_velocity.device)
    return ego_velocity[:, None, :] * times_s[None, :, None]


def constant_velocity_baseline(batch: Mapping[str, Tensor], ego_status_source: str) -> Tensor:
    """(B, 6, 2) m: the velocity held for 3 s; with ego status the GT ``ego_velocity``, without it the last
    past step's displacement (what a planner without the CAN bus knows; 0 where that step is missing)."""
    if ego_status_source == "gt":
        velocity = batch["ego_velocity"].float()
    else:
        last = batch["ego_past_traj"][:, -1].float() * batch["ego_past_mask"][:, -1:].float()
        velocity = -last / STEP_S
    return constant_velocity_plan(velocity)
