"""The Bench2Drive sensor rig (nuScenes-like six cameras + roof LiDAR) as CARLA mounts on the ego vehicle.

Mount positions are metres in the CARLA ego frame (x forward, y right, z up, origin at the vehicle's
transform); yaw is degrees, clockwise seen from above. These are the mounts the Bench2Drive dataset was
recorded with, so a closed-loop agent must request the same ones to see what training saw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Mount:
    """A sensor pose on the ego: CARLA ego-frame position (m) and yaw (deg); roll and pitch are zero."""

    x: float
    y: float
    z: float
    yaw_deg: float = 0.0

    def matrix(self) -> np.ndarray:
        """(4, 4) sensor -> CARLA ego transform, as CARLA's ``Transform.get_matrix`` builds it."""
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        return np.array([[c, -s, 0.0, self.x], [s, c, 0.0, self.y], [0.0, 0.0, 1.0, self.z],
                         [0.0, 0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class CameraSpec:
    """One RGB camera: mount, horizontal field of view (deg) and native image size (px)."""

    mount: Mount
    fov_deg: float
    width: int = 1600
    height: int = 900

    def intrinsics(self) -> np.ndarray:
        """(3, 3) pinhole K at the native size; CARLA cameras have square pixels, centred principal point."""
        f = self.width / (2.0 * math.tan(math.radians(self.fov_deg) / 2.0))
        return np.array([[f, 0.0, self.width / 2.0], [0.0, f, self.height / 2.0], [0.0, 0.0, 1.0]])


#: Camera rig in vlga camera order (docs/batch_format.md).
B2D_CAMERAS: dict[str, CameraSpec] = {
    "CAM_FRONT": CameraSpec(Mount(0.80, 0.0, 1.60, 0.0), 70.0),
    "CAM_FRONT_RIGHT": CameraSpec(Mount(0.27, 0.55, 1.60, 55.0), 70.0),
    "CAM_FRONT_LEFT": CameraSpec(Mount(0.27, -0.55, 1.60, -55.0), 70.0),
    "CAM_BACK": CameraSpec(Mount(-2.0, 0.0, 1.60, 180.0), 110.0),
    "CAM_BACK_LEFT": CameraSpec(Mount(-0.32, -0.55, 1.60, -110.0), 70.0),
    "CAM_BACK_RIGHT": CameraSpec(Mount(-0.32, 0.55, 1.60, 110.0), 70.0),
}

#: Roof LiDAR (Bench2Drive data collection); its frame is the reference frame of every trajectory.
B2D_LIDAR = Mount(-0.39, 0.0, 1.84, 0.0)

#: Folder under ``camera/`` holding each camera's JPEGs.
CAMERA_FOLDERS: dict[str, str] = {
    "CAM_FRONT": "rgb_front", "CAM_FRONT_RIGHT": "rgb_front_right", "CAM_FRONT_LEFT": "rgb_front_left",
    "CAM_BACK": "rgb_back", "CAM_BACK_LEFT": "rgb_back_left", "CAM_BACK_RIGHT": "rgb_back_right",
}
