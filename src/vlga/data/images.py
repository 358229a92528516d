"""Camera image loading at the training resolution and the matching per-axis intrinsics scaling."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from vlga.data.errors import DataError, DataFileNotFoundError

_JPEG_START, _JPEG_END = b"\xff\xd8", b"\xff\xd9"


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


def read_image(path: str | Path, native_hw: tuple[int, int]) -> np.ndarray:
    """Decode an image file -> (H, W, 3) uint8 BGR, refusing a missing, truncated or undecodable file and
    one whose size is not ``native_hw`` (the size its sample_data record states)."""
    path = Path(path)
    if not path.is_file():
        raise DataFileNotFoundError(f"{path}: camera image not found")
    data = path.read_bytes()
    # OpenCV decodes a JPEG cut short without complaint (grey below the cut): its end-of-image marker says.
    if data[:2] == _JPEG_START and data.rstrip(b"\0")[-2:] != _JPEG_END:
        raise DataError(f"{path}: JPEG is truncated ({len(data)} bytes, no end-of-image marker); "
                        f"re-download or re-extract it")
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR) if data else None
    if bgr is None:
        raise DataError(f"{path}: not a decodable image ({len(data)} bytes); re-download or re-extract it")
    if bgr.shape[:2] != tuple(native_hw):
        raise DataError(
            f"{path}: image is {bgr.shape[1]}x{bgr.shape[0]} but sample_data says "
            f"{native_hw[1]}x{native_hw[0]}"
        )
    return bgr


def load_image(path: str | Path, native_hw: tuple[int, int], target_hw: tuple[int, int]) -> np.ndarray:
    """Decode an image file -> (3, H, W) uint8 RGB at ``target_hw``; its size must equal ``native_hw``."""
    bgr = read_image(path, native_hw)
    if bgr.shape[:2] != tuple(target_hw):
        # INTER_AREA for downscaling avoids aliasing of thin lane markings.
        bgr = cv2.resize(bgr, (target_hw[1], target_hw[0]), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(bgr[:, :, ::-1].transpose(2, 0, 1))
