"""Bench2Drive's CARLA frames -> the vlga LIDAR frame.

CARLA (and every matrix in a Bench2Drive ``anno`` file) is left-handed: sensors and the ego have x forward,
y right, z up, and the ``world2*`` / ``*2ego`` matrices map between those frames. Camera matrices address
the Unreal camera frame (x forward, y right, z up); the pinhole ``intrinsic`` applies to the standard
camera frame (x right, y down, z forward). vlga's LIDAR frame is right-handed x right, y forward, z up,
so it is the CARLA LiDAR frame with x and y swapped.
"""

from __future__ import annotations

import numpy as np

#: CARLA sensor frame (x fwd, y right, z up) -> vlga LIDAR frame (x right, y fwd, z up); its own inverse.
CARLA_TO_VLGA = np.array([[0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0],
                          [0.0, 0.0, 0.0, 1.0]])
#: Standard camera frame (x right, y down, z fwd) -> Unreal camera frame (x fwd, y right, z up).
STD_CAM_TO_UE_CAM = np.array([[0.0, 0.0, 1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0],
                              [0.0, 0.0, 0.0, 1.0]])


def world_to_lidar(world2lidar: np.ndarray) -> np.ndarray:
    """CARLA ``world2lidar`` (4, 4) -> CARLA world -> vlga LIDAR (4, 4); it includes the handedness flip."""
    return CARLA_TO_VLGA @ np.asarray(world2lidar, dtype=np.float64)


def ego_to_lidar(lidar2ego: np.ndarray) -> np.ndarray:
    """CARLA ``lidar2ego`` (4, 4) -> CARLA ego frame (where ``.laz`` points live) -> vlga LIDAR (4, 4)."""
    return CARLA_TO_VLGA @ np.linalg.inv(np.asarray(lidar2ego, dtype=np.float64))


def cam_to_lidar(cam2ego: np.ndarray, lidar2ego: np.ndarray) -> np.ndarray:
    """CARLA ``cam2ego`` + ``lidar2ego`` -> standard camera frame -> vlga LIDAR (4, 4), a proper rotation."""
    return ego_to_lidar(lidar2ego) @ np.asarray(cam2ego, dtype=np.float64) @ STD_CAM_TO_UE_CAM


def rotate_angular_velocity(rotation: np.ndarray, angular_velocity: np.ndarray) -> np.ndarray:
    """(3, 3) rotation or reflection between frames, (3,) angular velocity rad/s -> (3,) in the target frame."""
    # An angular velocity is a pseudovector: a handedness flip (det -1, as in CARLA_TO_VLGA) also flips its sign.
    rotation = np.asarray(rotation, dtype=np.float64)
    return np.linalg.det(rotation) * (rotation @ np.asarray(angular_velocity, dtype=np.float64))


def carla_heading(yaw_deg: np.ndarray) -> np.ndarray:
    """(...,) CARLA yaw, degrees clockwise seen from above -> (..., 3) unit forward vectors, CARLA world."""
    yaw = np.deg2rad(np.asarray(yaw_deg, dtype=np.float64))
    return np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=-1)
