"""One tick of sensors and route state -> the model batch (B = 1), in docs/batch_format.md terms."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from vlga.closed_loop.rigs import Rig
from vlga.closed_loop.sensors import SensorFrame
from vlga.conventions.rig import CAMERAS
from vlga.data.bench2drive.frames import CARLA_TO_VLGA, cam_to_lidar, rotate_angular_velocity
from vlga.data.images import scale_intrinsics


@dataclass(frozen=True)
class EgoReading:
    """The batch's ego status: velocity (2,) m/s, acceleration (2,) m/s^2 and angular velocity (3,) rad/s
    (right-handed) on LIDAR axes, and the steer of the control in force (CARLA's [-1, 1], positive right)."""

    velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))
    accel: np.ndarray = field(default_factory=lambda: np.zeros(2))
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    last_steer: float = 0.0


def ego_reading(frame: SensorFrame, last_steer: float) -> EgoReading:
    """Speedometer and IMU -> the ego status on LIDAR axes, as the dataset reads the recorded ones
    (`vlga.data.bench2drive.targets`); ``last_steer``: the previous tick's control (0 before the first)."""
    # The IMU is mounted without rotation, so its CARLA axes are the ego's and the LiDAR's.
    axes = CARLA_TO_VLGA[:3, :3]
    return EgoReading(np.array([0.0, frame.speed]), (axes @ frame.accel)[:2],
                      rotate_angular_velocity(axes, frame.gyro),
                      float(last_steer))


def rig_calibration(image_hw: tuple[int, int], rig: Rig) -> tuple[np.ndarray, np.ndarray]:
    """(6, 3, 3) intrinsics at ``image_hw`` and (6, 4, 4) camera -> LIDAR of the agent's rig, float64 (the batch
    holds them as float32; the privileged GT pointmap projects with them as the dataset does, in float64)."""
    ks, extrinsics = [], []
    for cam in CAMERAS:
        spec = rig.cameras[cam]
        ks.append(scale_intrinsics(spec.intrinsics(), (spec.height, spec.width), image_hw))
        extrinsics.append(cam_to_lidar(spec.mount.matrix(), rig.lidar.matrix()))
    return np.stack(ks).astype(np.float64), np.stack(extrinsics).astype(np.float64)


def model_batch(images: np.ndarray, intrinsics: np.ndarray, cam_to_lidar_: np.ndarray, past: np.ndarray,
                past_mask: np.ndarray, ego: EgoReading, command: int, command_b2d: int, target_xy: np.ndarray,
                device: torch.device) -> dict[str, torch.Tensor]:
    """Batch-format tensors with a leading B = 1 on ``device``; ``target_point`` (1, 2) is the route target.

    ``ego_yaw_rate`` is the angular velocity's z (CCW); ``command`` 0 right / 1 left / 2 straight.
    """
    def t(array: np.ndarray, dtype: torch.dtype) -> torch.Tensor:
        return torch.as_tensor(np.asarray(array), dtype=dtype).unsqueeze(0).to(device)

    return {
        "images": t(images, torch.uint8),
        "intrinsics": t(intrinsics, torch.float32),
        "cam_to_lidar": t(cam_to_lidar_, torch.float32),
        "ego_past_traj": t(past, torch.float32),
        "ego_past_mask": t(past_mask, torch.bool),
        "ego_velocity": t(ego.velocity, torch.float32),
        "ego_accel": t(ego.accel, torch.float32),
        "ego_yaw_rate": t(np.float32(ego.angular_velocity[2]), torch.float32),
        "ego_angular_velocity": t(ego.angular_velocity, torch.float32),
        "ego_last_steer": t(np.float32(ego.last_steer), torch.float32),
        "command": t(np.int64(command), torch.int64),
        "command_b2d": t(np.int64(command_b2d), torch.int64),
        "target_point": t(target_xy, torch.float32),
    }
