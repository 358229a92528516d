"""Ground-truth pointmaps: LiDAR points projected into a camera, nearest point per pixel, stored sparse."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vlga.conventions.depth import DEPTH_RANGE_M
from vlga.data.geometry import transform_points


@dataclass(frozen=True)
class SparsePointmap:
    """Valid pixels of one camera: flat index ``row * W + col`` (int32, ascending), xyz (float32, LiDAR m)."""

    flat_index: np.ndarray
    xyz_lidar: np.ndarray


def project_pointmap(
    points_lidar: np.ndarray,
    lidar_to_cam: np.ndarray,
    k: np.ndarray,
    image_hw: tuple[int, int],
    depth_range_m: tuple[float, float] = DEPTH_RANGE_M,
) -> SparsePointmap:
    """(N, 3) points (current LIDAR_TOP) -> the pixels they hit in a camera, nearest point winning.

    ``lidar_to_cam`` maps LIDAR_TOP to the camera (x right, y down, z forward); ``k`` is the camera matrix
    at ``image_hw``; pixel (row, col) covers continuous coordinates [col, col+1) x [row, row+1).
    """
    h, w = image_hw
    cam = transform_points(lidar_to_cam, points_lidar)
    depth = cam[:, 2]
    keep = (depth >= depth_range_m[0]) & (depth <= depth_range_m[1])
    cam, pts, depth = cam[keep], points_lidar[keep], depth[keep]
    uv = (cam @ k.T)[:, :2] / depth[:, None]
    col = np.floor(uv[:, 0])
    row = np.floor(uv[:, 1])
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    flat = (row[inside] * w + col[inside]).astype(np.int64)
    pts, depth = pts[inside], depth[inside]
    # Sort by pixel, then depth: the first entry of each pixel run is its nearest point.
    order = np.lexsort((depth, flat))
    flat, pts = flat[order], pts[order]
    first = np.ones(flat.shape, dtype=bool)
    first[1:] = flat[1:] != flat[:-1]
    return SparsePointmap(flat[first].astype(np.int32), pts[first].astype(np.float32))


def densify_pointmap(
    flat_index: np.ndarray, xyz: np.ndarray, image_hw: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """Sparse (P,) indices + (P, 3) xyz -> dense (H, W, 3) float32 (0 where empty), (H, W) bool validity."""
    h, w = image_hw
    dense = np.zeros((h * w, 3), dtype=np.float32)
    valid = np.zeros(h * w, dtype=bool)
    dense[flat_index] = xyz
    valid[flat_index] = True
    return dense.reshape(h, w, 3), valid.reshape(h, w)
