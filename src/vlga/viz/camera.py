"""Project LIDAR_TOP ground-plane trajectories into one pinhole camera and draw them on its image.

Frames: waypoints (N, 2) m in the current LIDAR_TOP frame (x right, y forward); they are lifted to
z = ``ground_z_m`` (nuScenes LIDAR_TOP sits ≈ 1.84 m above the road, hence −1.84 m by default).
``cam_to_lidar`` (4, 4) maps camera (x right, y down, z forward, OpenCV) to LIDAR_TOP; ``intrinsics`` (3, 3)
is K at the image's resolution.
"""

from __future__ import annotations

import cv2
import numpy as np

from vlga.viz.colors import GT_BGR, PRED_BGR
from vlga.viz.image_io import check_bgr_image

NUSCENES_LIDAR_GROUND_Z_M = -1.84
MIN_DEPTH_M = 0.5


def _check_camera(intrinsics: np.ndarray, cam_to_lidar: np.ndarray) -> None:
    if np.shape(intrinsics) != (3, 3):
        raise ValueError(f"intrinsics must have shape (3, 3), got {np.shape(intrinsics)}")
    if np.shape(cam_to_lidar) != (4, 4):
        raise ValueError(f"cam_to_lidar must have shape (4, 4), got {np.shape(cam_to_lidar)}")


def lidar_to_camera(points_lidar_m: np.ndarray, cam_to_lidar: np.ndarray) -> np.ndarray:
    """Points (N, 3) m LIDAR_TOP -> (N, 3) m camera frame (OpenCV axes)."""
    lidar_to_cam = np.linalg.inv(np.asarray(cam_to_lidar, dtype=np.float64))
    return np.asarray(points_lidar_m, dtype=np.float64) @ lidar_to_cam[:3, :3].T + lidar_to_cam[:3, 3]


def camera_to_pixels(points_cam_m: np.ndarray, intrinsics: np.ndarray) -> np.ndarray:
    """Points (N, 3) m camera frame, depth > 0 -> (N, 2) pixel (u right, v down)."""
    homogeneous = points_cam_m @ np.asarray(intrinsics, dtype=np.float64).T
    return homogeneous[:, :2] / homogeneous[:, 2:3]


def ground_points(traj_xy_m: np.ndarray, ground_z_m: float) -> np.ndarray:
    """Waypoints (N, 2) m LIDAR_TOP -> (N, 3) m on the plane z = ground_z_m."""
    traj = np.asarray(traj_xy_m, dtype=np.float64)
    if traj.ndim != 2 or traj.shape[1] != 2:
        raise ValueError(f"traj_xy_m must have shape (N, 2), got {traj.shape}")
    return np.concatenate([traj, np.full((len(traj), 1), float(ground_z_m))], axis=1)


def _clip_segment_to_depth(a: np.ndarray, b: np.ndarray, min_depth_m: float):
    """Segment a-b (camera frame) cut to depth >= min_depth_m, or None when wholly behind."""
    if a[2] < min_depth_m and b[2] < min_depth_m:
        return None
    if a[2] < min_depth_m or b[2] < min_depth_m:
        t = (min_depth_m - a[2]) / (b[2] - a[2])
        cut = a + t * (b - a)
        a, b = (cut, b) if a[2] < min_depth_m else (a, cut)
    return a, b


def draw_trajectory(
    image: np.ndarray,
    traj_xy_m: np.ndarray,
    intrinsics: np.ndarray,
    cam_to_lidar: np.ndarray,
    color_bgr: tuple[int, int, int],
    ground_z_m: float = NUSCENES_LIDAR_GROUND_Z_M,
    thickness_px: int = 3,
) -> np.ndarray:
    """Waypoints (N, 2) m LIDAR_TOP as polyline + dots on a copy of image (H, W, 3) uint8 BGR."""
    canvas = check_bgr_image(image).copy()
    _check_camera(intrinsics, cam_to_lidar)
    points_cam = lidar_to_camera(ground_points(traj_xy_m, ground_z_m), cam_to_lidar)
    for a, b in zip(points_cam[:-1], points_cam[1:], strict=True):
        segment = _clip_segment_to_depth(a, b, MIN_DEPTH_M)
        if segment is None:
            continue
        (u0, v0), (u1, v1) = np.round(camera_to_pixels(np.stack(segment), intrinsics)).astype(np.int64)
        clipped, p0, p1 = cv2.clipLine(
            (0, 0, canvas.shape[1], canvas.shape[0]), (int(u0), int(v0)), (int(u1), int(v1))
        )
        if clipped:
            cv2.line(canvas, p0, p1, color_bgr, thickness_px, cv2.LINE_AA)
    in_front = points_cam[:, 2] >= MIN_DEPTH_M
    for u, v in np.round(camera_to_pixels(points_cam[in_front], intrinsics)).astype(np.int64):
        if 0 <= u < canvas.shape[1] and 0 <= v < canvas.shape[0]:
            cv2.circle(canvas, (int(u), int(v)), thickness_px + 2, color_bgr, -1, cv2.LINE_AA)
    return canvas


def draw_trajectories(
    image: np.ndarray,
    pred_traj_m: np.ndarray,
    gt_traj_m: np.ndarray | None,
    intrinsics: np.ndarray,
    cam_to_lidar: np.ndarray,
    ground_z_m: float = NUSCENES_LIDAR_GROUND_Z_M,
) -> np.ndarray:
    """Ground truth (green) then prediction (amber) on top, both (N, 2) m LIDAR_TOP, on a copy of image."""
    canvas = image
    if gt_traj_m is not None:
        canvas = draw_trajectory(canvas, gt_traj_m, intrinsics, cam_to_lidar, GT_BGR, ground_z_m)
    return draw_trajectory(canvas, pred_traj_m, intrinsics, cam_to_lidar, PRED_BGR, ground_z_m)
