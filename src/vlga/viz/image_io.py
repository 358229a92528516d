"""Image checks and PNG output for the uint8 BGR (H, W, 3) pictures of vlga.viz."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from vlga.atomic import atomic_write_bytes


def check_bgr_image(image: np.ndarray, name: str = "image") -> np.ndarray:
    """Return image if it is a uint8 (H, W, 3) array, else raise naming the argument."""
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        shape = getattr(image, "shape", None)
        dtype = getattr(image, "dtype", type(image).__name__)
        raise ValueError(f"{name} must be a uint8 (H, W, 3) BGR array, got {dtype} {shape}")
    return image


def save_png(path: str | os.PathLike, image: np.ndarray) -> Path:
    """Write a uint8 BGR (H, W, 3) image as PNG, atomically; returns the path."""
    check_bgr_image(image)
    out = Path(path)
    if out.suffix.lower() != ".png":
        raise ValueError(f"path must end in .png, got {out}")
    out.parent.mkdir(parents=True, exist_ok=True)
    ok, encoded = cv2.imencode(".png", image)
    if not ok:
        raise OSError(f"OpenCV could not encode a PNG for {out}")
    return atomic_write_bytes(out, encoded.tobytes())
