"""LIDAR_TOP `.pcd.bin` loading (float32 x, y, z, intensity, ring) and motion-compensated accumulation."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vlga.data.errors import DataError, DataFileNotFoundError
from vlga.data.geometry import invert_pose, transform_points
from vlga.data.tables import Frame, NuScenesTables, Record

LIDAR_COLUMNS = 5


def load_lidar_points(path: str | Path) -> np.ndarray:
    """Read a nuScenes LiDAR file -> (N, 5) float32 in that sweep's LIDAR_TOP frame."""
    path = Path(path)
    if not path.exists():
        raise DataFileNotFoundError(f"{path}: LiDAR file not found")
    raw = np.fromfile(path, dtype=np.float32)
    if raw.size % LIDAR_COLUMNS:
        raise DataError(f"{path}: {raw.nbytes} bytes is not a whole number of float32x5 points (truncated?)")
    return raw.reshape(-1, LIDAR_COLUMNS)


def write_lidar_points(path: str | Path, points: np.ndarray) -> None:
    """Write (N, 5) points as the raw little-endian float32 `.pcd.bin` nuScenes uses."""
    if points.ndim != 2 or points.shape[1] != LIDAR_COLUMNS:
        raise DataError(f"{path}: LiDAR points must be (N, {LIDAR_COLUMNS}), got {points.shape}")
    np.ascontiguousarray(points, dtype="<f4").tofile(path)


def accumulate_sweeps(tables: NuScenesTables, keyframe: Record, num_sweeps: int) -> np.ndarray:
    """Keyframe sweep plus up to ``num_sweeps`` earlier ones -> (N, 3) xyz in the keyframe LIDAR_TOP frame.

    Each sweep goes sensor -> its own ego pose -> global -> keyframe ego -> keyframe LiDAR, which removes
    the ego motion between sweeps (other agents' motion remains, as in every LiDAR-accumulation GT).
    """
    ref = tables.frame(keyframe)
    global_to_ref = invert_pose(ref.sensor_to_global)
    clouds = [load_lidar_points(tables.path(keyframe))[:, :3]]
    for sweep in tables.previous_sweeps(keyframe, num_sweeps):
        frame: Frame = tables.frame(sweep)
        xyz = load_lidar_points(tables.path(sweep))[:, :3].astype(np.float64)
        clouds.append(transform_points(global_to_ref @ frame.sensor_to_global, xyz))
    return np.concatenate(clouds, axis=0).astype(np.float64)
