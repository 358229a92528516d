"""Agent-box residual for the detection set loss: 9-d boxes (x, y, z, w, l, h, yaw, vx, vy), LIDAR_TOP."""

from __future__ import annotations

import math

import torch
from torch import Tensor

YAW_INDEX = 6


def box_residual(pred: Tensor, gt: Tensor) -> Tensor:
    """|pred − gt| per box dimension (..., 9), the yaw difference wrapped to [0, π] (±π is one heading)."""
    diff = (pred - gt).abs()
    yaw = torch.remainder(diff[..., YAW_INDEX], 2 * math.pi)
    return torch.cat(
        [diff[..., :YAW_INDEX], torch.minimum(yaw, 2 * math.pi - yaw)[..., None], diff[..., YAW_INDEX + 1 :]],
        dim=-1,
    )
