"""Sensor rig of the synthetic ego: LIDAR_TOP and six cameras, poses in the ego frame (x fwd, y left, z up)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vlga.data.geometry import make_pose, yaw_to_quat

#: nuScenes mounts LIDAR_TOP rotated -90 deg about z: its x points right and y forward.
LIDAR_TRANSLATION_M = (0.94, 0.0, 1.84)
LIDAR_YAW_RAD = -np.pi / 2

#: channel -> (yaw of the optical axis in the ego frame in degrees, mount xyz in metres, timestamp offset s).
CAMERA_MOUNTS: dict[str, tuple[float, tuple[float, float, float], float]] = {
    "CAM_FRONT": (0.0, (1.70, 0.0, 1.55), 0.000),
    "CAM_FRONT_RIGHT": (-55.0, (1.50, -0.50, 1.55), 0.008),
    "CAM_FRONT_LEFT": (55.0, (1.50, 0.50, 1.55), -0.008),
    "CAM_BACK": (180.0, (0.00, 0.0, 1.55), 0.025),
    "CAM_BACK_LEFT": (110.0, (1.00, 0.50, 1.55), -0.017),
    "CAM_BACK_RIGHT": (-110.0, (1.00, -0.50, 1.55), 0.017),
}
HORIZONTAL_FOV_DEG = 70.0


@dataclass(frozen=True)
class CameraModel:
    """One camera: (4, 4) camera -> ego (camera axes x right, y down, z forward), (3, 3) K, time offset."""

    channel: str
    cam_to_ego: np.ndarray
    k: np.ndarray
    time_offset_s: float


def lidar_to_ego() -> np.ndarray:
    """(4, 4) LIDAR_TOP -> ego."""
    return make_pose(yaw_to_quat(LIDAR_YAW_RAD), LIDAR_TRANSLATION_M)


def cameras(image_hw: tuple[int, int]) -> list[CameraModel]:
    """The six cameras at native size ``image_hw`` (H, W), square pixels, principal point at the centre."""
    h, w = image_hw
    f = (w / 2) / np.tan(np.radians(HORIZONTAL_FOV_DEG / 2))
    k = np.array([[f, 0, w / 2], [0, f, h / 2], [0, 0, 1]])
    out = []
    for channel, (yaw_deg, xyz, dt) in CAMERA_MOUNTS.items():
        yaw = np.radians(yaw_deg)
        forward = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        right = np.array([np.sin(yaw), -np.cos(yaw), 0.0])
        down = np.array([0.0, 0.0, -1.0])
        pose = np.eye(4)
        pose[:3, :3] = np.stack([right, down, forward], axis=1)
        pose[:3, 3] = xyz
        out.append(CameraModel(channel, pose, k, dt))
    return out
