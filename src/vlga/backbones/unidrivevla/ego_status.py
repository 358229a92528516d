"""UniDriveVLA's ego status from a vlga batch.

UniDriveVLA conditions its action expert on (and its perception decoder predicts) the first 6 entries of the
nuScenes converter's ego status: the CAN-bus pose message's acceleration and rotation rate in the ego frame
(x forward, y left, z up; m/s², rad/s). That acceleration comes from an accelerometer, so level driving reads
about +9.5 … 9.8 m/s² on z. vlga's batches carry the planar part only (``ego_accel`` on LIDAR_TOP axes,
x right / y forward, and ``ego_yaw_rate``), so the rest is filled with level driving: a_z = g, no roll or pitch
rate.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from torch import Tensor

STANDARD_GRAVITY_M_S2 = 9.80665
STATUS_DIMS = 6


def ego_status_from_batch(batch: Mapping[str, Any]) -> Tensor:
    """ego_accel (B, 2) LIDAR_TOP m/s², ego_yaw_rate (B,) rad/s -> (B, 6): a_x, a_y, a_z (ego frame, m/s²),
    roll, pitch, yaw rate (rad/s)."""
    for key in ("ego_accel", "ego_yaw_rate"):
        if key not in batch:
            raise KeyError(f"UniDriveVLA ego status needs batch['{key}']")
    accel, yaw_rate = batch["ego_accel"].float(), batch["ego_yaw_rate"].float()
    zero = torch.zeros_like(yaw_rate)
    return torch.stack([accel[:, 1], -accel[:, 0], torch.full_like(zero, STANDARD_GRAVITY_M_S2), zero, zero, yaw_rate],
                       dim=-1)
