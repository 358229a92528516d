"""A random batch in docs/batch_format.md's layout at any size, for shape-only runs (paper-scale tracing,
benchmarks): plausible value ranges, no dataset."""

from __future__ import annotations

import torch

from vlga.conventions.bev import OCC_GRID_SIZE
from vlga.conventions.horizon import NUM_COMMANDS, NUM_FUTURE_STEPS, NUM_PAST_STEPS, STEP_S
from vlga.conventions.rig import CAMERAS
from vlga.data.classes import DETECTION_CLASSES


def random_batch(batch_size: int, image_hw: tuple[int, int], num_boxes: int = 8, seed: int = 0) -> dict:
    """Every batch-format key at (B, V = 6, H, W), images already float in [0, 1] as after the device
    transfer; GT points about 10 m ahead of identity cameras, half of them valid; straight on at 5 m/s."""
    g = torch.Generator().manual_seed(seed)
    b, v, m, s = batch_size, len(CAMERAS), num_boxes, NUM_FUTURE_STEPS
    h, w = image_hw
    valid = torch.rand(b, v, h, w, generator=g) > 0.5
    pointmap = torch.randn(b, v, h, w, 3, generator=g)
    pointmap[..., 2] += 10.0
    future_s = STEP_S * torch.arange(1, s + 1, dtype=torch.float32)
    past_s = -STEP_S * torch.arange(NUM_PAST_STEPS, 0, -1, dtype=torch.float32)
    boxes = torch.randn(b, m, 9, generator=g) * 10
    return {
        "images": torch.rand(b, v, 3, h, w, generator=g),
        "intrinsics": torch.tensor([[w, 0.0, w / 2], [0.0, w, h / 2], [0.0, 0.0, 1.0]]).repeat(b, v, 1, 1),
        "cam_to_lidar": torch.eye(4).expand(b, v, 4, 4).clone(),
        "pointmap": pointmap * valid[..., None],
        "pointmap_valid": valid,
        "ego_fut_traj": torch.stack([torch.zeros(b, s), 5.0 * future_s.expand(b, s)], dim=-1),
        "ego_fut_mask": torch.ones(b, s, dtype=torch.bool),
        "ego_past_traj": torch.stack([torch.zeros(b, NUM_PAST_STEPS), 5.0 * past_s.expand(b, -1)], dim=-1),
        "ego_past_mask": torch.ones(b, NUM_PAST_STEPS, dtype=torch.bool),
        "ego_velocity": torch.tensor([0.0, 5.0]).expand(b, 2).clone(),
        "ego_accel": 0.1 * torch.randn(b, 2, generator=g),
        "ego_yaw_rate": torch.zeros(b),
        "command": torch.randint(0, NUM_COMMANDS, (b,), generator=g),
        "gt_boxes": boxes,
        "gt_labels": torch.randint(0, len(DETECTION_CLASSES), (b, m), generator=g),
        "gt_boxes_mask": torch.ones(b, m, dtype=torch.bool),
        "gt_instance": torch.arange(m).expand(b, m).clone(),
        "gt_fut_boxes": boxes[:, None].expand(b, s, m, 9).clone(),
        "gt_fut_boxes_mask": torch.ones(b, s, m, dtype=torch.bool),
        "occupancy": (torch.rand(b, s, OCC_GRID_SIZE, OCC_GRID_SIZE, generator=g) > 0.9).to(torch.uint8),
    }
