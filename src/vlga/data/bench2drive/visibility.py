"""Bench2DriveZoo's box visibility test (``prepare_B2D.py``) on the recorded depth cameras.

A box counts when, in at least one camera, more than one of its 8 corners is visible and fewer than 7 lie
outside the image. A corner in front of the camera (depth > 0) is *outside* when it is beyond 75 m or off
the image, else *visible* unless the depth map is nearer than the corner at all of the four diagonal
neighbours of its pixel that are on the image (none on the image counts as hidden); corners behind the
camera count as neither. Depth images are ``camera/depth_*/NNNNN.png``, metres as 8-bit grey (saturated at
255), read from the first channel as the zoo does. Corners are the box's true corners (centre, half
extents, yaw); the zoo's converter turns them the opposite way about the centre, which only matters for
boxes seen at an angle.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from vlga.data.bench2drive.frames import STD_CAM_TO_UE_CAM
from vlga.data.bench2drive.rig import CAMERA_FOLDERS
from vlga.data.errors import DataError, DataFileNotFoundError

MAX_RENDER_DEPTH_M = 75.0
#: More than this many visible corners in one camera ...
MIN_VISIBLE_CORNERS = 1
#: ... and fewer than this many outside it.
MAX_OUTSIDE_CORNERS = 7
_DIAGONALS = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]])


class DepthView:
    """One camera of one frame: (3, 3) K, (4, 4) CARLA world -> standard camera frame, image (H, W), depth m.

    ``depth`` is an (H, W) array or a depth PNG path, decoded on first use: decoding dominates the cost, and a
    camera no box corner lands in is never read.
    """

    def __init__(self, k: np.ndarray, world_to_cam: np.ndarray, hw: tuple[int, int],
                 depth: np.ndarray | Path) -> None:
        self.k = k
        self.world_to_cam = world_to_cam
        self.hw = hw
        self._depth = depth

    @property
    def depth_m(self) -> np.ndarray:
        if isinstance(self._depth, Path):
            depth = read_depth(self._depth)
            if depth.shape != self.hw:
                raise DataError(f"{self._depth}: depth image is {depth.shape}, its camera {self.hw}")
            self._depth = depth
        return self._depth


def depth_path(route_dir: Path, camera: str, frame: int) -> Path:
    return route_dir / "camera" / CAMERA_FOLDERS[camera].replace("rgb_", "depth_") / f"{frame:05d}.png"


def read_depth(path: Path) -> np.ndarray:
    """(H, W) float32 metres from a Bench2Drive depth PNG."""
    if not path.exists():
        raise DataFileNotFoundError(f"{path}: depth image not found (box visibility reads the depth cameras)")
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise DataError(f"{path}: not a readable image")
    return image[..., 0].astype(np.float32)


def box_corners(center: np.ndarray, extent: np.ndarray, yaw_deg: float) -> np.ndarray:
    """(8, 3) CARLA world corners of a box: centre, half extents (forward, right, up), CARLA yaw."""
    signs = np.array([[sx, sy, sz] for sx in (1, -1) for sy in (1, -1) for sz in (1, -1)], dtype=np.float64)
    local = signs * np.asarray(extent, dtype=np.float64)
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.asarray(center, dtype=np.float64) + local @ rot.T


def world_to_std_cam(world2cam: np.ndarray) -> np.ndarray:
    """A Bench2Drive ``world2cam`` (to the Unreal camera frame) -> CARLA world -> standard camera frame."""
    return np.linalg.inv(STD_CAM_TO_UE_CAM) @ np.asarray(world2cam, dtype=np.float64)


def _camera_counts(corners: np.ndarray, view: DepthView) -> tuple[int, int]:
    """(visible, outside) corner counts in one camera."""
    cam = (view.world_to_cam[:3, :3] @ corners.T).T + view.world_to_cam[:3, 3]
    h, w = view.hw
    visible = outside = 0
    for x, y, z in cam:
        if z <= 0:
            continue
        u, v = (view.k @ np.array([x, y, z]))[:2] / z
        if not (z < MAX_RENDER_DEPTH_M and 0 <= v < h and 0 <= u < w):
            outside += 1
            continue
        rows, cols = int(v) + _DIAGONALS[:, 0], int(u) + _DIAGONALS[:, 1]
        on_image = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        hidden = bool(np.all(view.depth_m[rows[on_image], cols[on_image]] < z))
        visible += not hidden
    return visible, outside


def is_visible(corners: np.ndarray, views: list[DepthView]) -> bool:
    """Whether any camera sees the box by the zoo's rule; (8, 3) CARLA world corners."""
    for view in views:
        visible, outside = _camera_counts(corners, view)
        if visible > MIN_VISIBLE_CORNERS and outside < MAX_OUTSIDE_CORNERS:
            return True
    return False
