"""One tick of sensors and route state -> the model batch (B = 1), in docs/batch_format.md terms."""

from __future__ import annotations

import numpy as np
import torch

from vlga.closed_loop.rigs import Rig
from vlga.conventions.rig import CAMERAS
from vlga.data.bench2drive.frames import cam_to_lidar
from vlga.data.images import scale_intrinsics


def rig_calibration(image_hw: tuple[int, int], rig: Rig) -> tuple[np.ndarray, np.ndarray]:
    """(6, 3, 3) intrinsics at ``image_hw`` and (6, 4, 4) camera -> LIDAR of the agent's rig, float32."""
    ks, extrinsics = [], []
    for cam in CAMERAS:
        spec = rig.cameras[cam]
        ks.append(scale_intrinsics(spec.intrinsics(), (spec.height, spec.width), image_hw))
        extrinsics.append(cam_to_lidar(spec.mount.matrix(), rig.lidar.matrix()))
    return np.stack(ks).astype(np.float32), np.stack(extrinsics).astype(np.float32)


def model_batch(images: np.ndarray, intrinsics: np.ndarray, cam_to_lidar_: np.ndarray, past: np.ndarray,
                past_mask: np.ndarray, velocity: np.ndarray, accel: np.ndarray, yaw_rate: float, command: int,
                command_b2d: int, target_xy: np.ndarray, device: torch.device) -> dict[str, torch.Tensor]:
    """Batch-format tensors with a leading B = 1 on ``device``; ``target_point`` (1, 2) is the route target.

    Ego status is on LIDAR axes (m/s, m/s^2, rad/s CCW); ``command`` 0 right / 1 left / 2 straight.
    """
    def t(array: np.ndarray, dtype: torch.dtype) -> torch.Tensor:
        return torch.as_tensor(np.asarray(array), dtype=dtype).unsqueeze(0).to(device)

    return {
        "images": t(images, torch.uint8),
        "intrinsics": t(intrinsics, torch.float32),
        "cam_to_lidar": t(cam_to_lidar_, torch.float32),
        "ego_past_traj": t(past, torch.float32),
        "ego_past_mask": t(past_mask, torch.bool),
        "ego_velocity": t(velocity, torch.float32),
        "ego_accel": t(accel, torch.float32),
        "ego_yaw_rate": t(np.float32(yaw_rate), torch.float32),
        "command": t(np.int64(command), torch.int64),
        "command_b2d": t(np.int64(command_b2d), torch.int64),
        "target_point": t(target_xy, torch.float32),
    }
