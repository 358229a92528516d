"""LIDAR_TOP `.pcd.bin` loading (float32 x, y, z, intensity, ring) and motion-compensated accumulation."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vlga.data.errors import DataError, DataFileNotFoundError
from vlga.data.geometry import invert_pose, transform_points
from vlga.data.tables import NuScenesTables, Record

LIDAR_COLUMNS = 5


def load_lidar_points(path: str | Path) -> np.ndarray:
    """Read a nuScenes LiDAR file -> (N, 5) float32 in that sweep's LIDAR_TOP frame.

    The byte length is checked before the values are: a file cut at a multiple of 4 bytes would otherwise
    read as fewer points. An empty file, or any non-finite value, is refused too.
    """
    path = Path(path)
    if not path.is_file():
        raise DataFileNotFoundError(f"{path}: LiDAR file not found")
    point_bytes = LIDAR_COLUMNS * np.dtype("<f4").itemsize
    size = path.stat().st_size
    if size == 0 or size % point_bytes:
        raise DataError(f"{path}: {size} bytes is not a positive whole number of {point_bytes}-byte float32x5 "
                        f"points (truncated or empty?); re-download or re-extract this file")
    points = np.fromfile(path, dtype="<f4").reshape(-1, LIDAR_COLUMNS)
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        raise DataError(f"{path}: point {int(np.argmax(bad))} of {len(points)} is not finite "
                        f"({int(bad.sum())} such points); the file is corrupt, re-download it")
    return points


def write_lidar_points(path: str | Path, points: np.ndarray) -> None:
    """Write (N, 5) points as the raw little-endian float32 `.pcd.bin` nuScenes uses."""
    if points.ndim != 2 or points.shape[1] != LIDAR_COLUMNS:
        raise DataError(f"{path}: LiDAR points must be (N, {LIDAR_COLUMNS}), got {points.shape}")
    np.ascontiguousarray(points, dtype="<f4").tofile(path)


def accumulate_sweeps(tables: NuScenesTables, keyframe: Record, num_sweeps: int) -> np.ndarray:
    """Keyframe sweep plus up to ``num_sweeps`` earlier ones -> (N, 3) xyz in the keyframe LIDAR_TOP frame
    (:func:`merge_sweeps`)."""
    earlier = [(tables.frame(sweep).sensor_to_global, load_lidar_points(tables.path(sweep))[:, :3])
               for sweep in tables.previous_sweeps(keyframe, num_sweeps)]
    return merge_sweeps(load_lidar_points(tables.path(keyframe))[:, :3], tables.frame(keyframe).sensor_to_global,
                        earlier)


def merge_sweeps(reference: np.ndarray, reference_to_global: np.ndarray,
                 earlier: Sequence[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """A reference sweep's (N, 3) points (its own frame; may be empty) and earlier sweeps, each (sensor ->
    global pose (4, 4), (M, 3) points in that sensor's frame), newest first -> (N + sum M, 3) float64 in the
    reference frame, reference first.

    Each earlier sweep goes sensor -> its own ego pose -> global -> reference, which removes the ego motion
    between sweeps (other agents' motion remains, as in every LiDAR-accumulation GT).
    """
    global_to_ref = invert_pose(reference_to_global)
    clouds = [reference] + [transform_points(global_to_ref @ pose, xyz.astype(np.float64)) for pose, xyz in earlier]
    return np.concatenate(clouds, axis=0).astype(np.float64)
