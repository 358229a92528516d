"""Camera image loading at the training resolution and the matching per-axis intrinsics scaling."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from vlga.data.errors import DataError, DataFileNotFoundError


def scale_intrinsics(k: np.ndarray, native_hw: tuple[int, int], target_hw: tuple[int, int]) -> np.ndarray:
    """(3, 3) K at ``native_hw`` -> K at ``target_hw``; rows 0 and 1 scale by W and H ratios separately.

    Exact under the convention that pixel i spans [i, i + 1) in continuous image coordinates.
    """
    sx = target_hw[1] / native_hw[1]
    sy = target_hw[0] / native_hw[0]
    out = np.array(k, dtype=np.float64)
    out[0] *= sx
    out[1] *= sy
    return out


def load_image(path: str | Path, native_hw: tuple[int, int], target_hw: tuple[int, int]) -> np.ndarray:
    """Decode an image file -> (3, H, W) uint8 RGB at ``target_hw``; its size must equal ``native_hw``."""
    path = Path(path)
    if not path.exists():
        raise DataFileNotFoundError(f"{path}: camera image not found")
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise DataError(f"{path}: not a decodable image")
    if bgr.shape[:2] != tuple(native_hw):
        raise DataError(
            f"{path}: image is {bgr.shape[1]}x{bgr.shape[0]} but sample_data says "
            f"{native_hw[1]}x{native_hw[0]}"
        )
    if bgr.shape[:2] != tuple(target_hw):
        # INTER_AREA for downscaling avoids aliasing of thin lane markings.
        bgr = cv2.resize(bgr, (target_hw[1], target_hw[0]), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(bgr[:, :, ::-1].transpose(2, 0, 1))
