"""Ego targets from Bench2Drive annotations, in the current vlga LIDAR frame (x right, y forward, metres)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vlga.conventions.rig import LIDAR
from vlga.data.bench2drive.frames import ego_to_lidar, rotate_angular_velocity, world_to_lidar
from vlga.data.bench2drive.layout import Anno, field, matrix
from vlga.data.errors import DataError
from vlga.data.geometry import transform_points
from vlga.data.source import EgoStatus


def lidar_matrix(anno: Anno, path: Path, key: str) -> np.ndarray:
    """The (4, 4) CARLA matrix ``sensors.LIDAR_TOP.<key>`` of a frame (``world2lidar``, ``lidar2ego``)."""
    sensors = field(anno, "sensors", path)
    return matrix(field(sensors, LIDAR, path, "sensors."), key, path, f"sensors.{LIDAR}.")


def lidar_world_to_vlga(anno: Anno, path: Path) -> np.ndarray:
    """(4, 4) CARLA world -> this frame's vlga LIDAR frame."""
    return world_to_lidar(lidar_matrix(anno, path, "world2lidar"))


def lidar_ego_to_vlga(anno: Anno, path: Path) -> np.ndarray:
    """(4, 4) CARLA ego frame (where LiDAR points are stored) -> this frame's vlga LIDAR frame."""
    return ego_to_lidar(lidar_matrix(anno, path, "lidar2ego"))


def lidar_origins(world_to_now: np.ndarray, others: list[tuple[Anno, Path] | None]) -> tuple[
        np.ndarray, np.ndarray]:
    """LiDAR origins of other frames in the current vlga LIDAR frame -> (T, 2) metres and (T,) validity.

    The LiDAR is rigid on the ego, so this is the ego path as nuScenes' waypoints define it.
    """
    traj = np.zeros((len(others), 2), dtype=np.float32)
    mask = np.zeros(len(others), dtype=bool)
    for i, other in enumerate(others):
        if other is None:
            continue
        origin_world = np.linalg.inv(lidar_world_to_vlga(*other))[:3, 3]
        traj[i] = transform_points(world_to_now, origin_world[None])[0, :2]
        mask[i] = True
    return traj, mask


def _imu(anno: Anno, path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CARLA ego -> vlga LIDAR rotation (3, 3); the IMU's accelerometer, gyroscope (3,), CARLA ego frame."""
    accel = np.nan_to_num(np.asarray(field(anno, "acceleration", path), dtype=np.float64))
    gyro = np.nan_to_num(np.asarray(field(anno, "angular_velocity", path), dtype=np.float64))
    if accel.shape != (3,) or gyro.shape != (3,):
        raise DataError(f"{path}: 'acceleration' and 'angular_velocity' must have 3 values each")
    return lidar_ego_to_vlga(anno, path)[:3, :3], accel, gyro


def ego_status(anno: Anno, path: Path) -> EgoStatus:
    """Speedometer, IMU accelerometer and gyroscope of this frame on vlga LIDAR axes.

    ``speed`` is along the ego's forward axis (m/s); ``acceleration`` and ``angular_velocity`` are the IMU's
    CARLA ego-frame readings (m/s^2, rad/s, z clockwise-positive), so the CCW yaw rate is
    ``-angular_velocity[2]``.
    """
    rot, accel, gyro = _imu(anno, path)
    speed = float(np.nan_to_num(float(field(anno, "speed", path) or 0.0)))
    velocity = rot @ np.array([speed, 0.0, 0.0])
    return EgoStatus(velocity[:2].astype(np.float32), (rot @ accel)[:2].astype(np.float32), float(-gyro[2]))


def ego_angular_velocity(anno: Anno, path: Path) -> np.ndarray:
    """The IMU gyroscope as a right-handed angular velocity on vlga LIDAR axes -> (3,) float32 rad/s; its z is
    :func:`ego_status`'s CCW yaw rate."""
    rot, _, gyro = _imu(anno, path)
    return rotate_angular_velocity(rot, gyro).astype(np.float32)


def last_steer(anno: Anno, path: Path) -> float:
    """The steer in force when the frame was recorded (CARLA's [-1, 1], positive right).

    The collector stores the vehicle's control as it reads it at the tick (``get_control()``), the one the
    expert chose at the previous frame: the anno's own ``steer`` is the closed-loop agent's previous control.
    Deviation: UniDriveVLA takes that step's steer from the expert's discrete action in
    ``expert_assessment/<frame - 1>.npz``, a pickle vlga does not load; the anno has that decision as applied.
    """
    value = field(anno, "steer", path)
    try:
        return float(np.nan_to_num(float(value)))
    except (TypeError, ValueError):
        raise DataError(f"{path}: field 'steer' must be a number, got {value!r}") from None
