"""Bench2Drive LiDAR files -> (N, 3) points in the CARLA ego frame (x forward, y right, z up, metres).

The release stores each sweep LASzip-compressed (``.laz``, needs the optional ``laspy`` + ``lazrs``
packages); converted copies may be ``.npy`` of shape (N, >=3) or raw little-endian float32 ``.bin`` with
``BIN_COLUMNS`` values per point (x, y, z, intensity). All three hold the same ego-frame xyz.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vlga.data.errors import DataError

BIN_COLUMNS = 4


def load_b2d_points(path: Path) -> np.ndarray:
    """Read one sweep -> (N, 3) float64 xyz, CARLA ego frame."""
    suffix = path.suffix.lower()
    if suffix == ".laz":
        xyz = _read_laz(path)
    elif suffix == ".npy":
        try:
            xyz = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise DataError(f"{path}: unreadable .npy LiDAR file ({exc})") from None
        if xyz.ndim != 2 or xyz.shape[1] < 3:
            raise DataError(f"{path}: LiDAR array must be (N, >=3), got {xyz.shape}")
    elif suffix == ".bin":
        raw = np.fromfile(path, dtype="<f4")
        if raw.size % BIN_COLUMNS:
            raise DataError(f"{path}: {raw.nbytes} bytes is not a whole number of "
                            f"float32x{BIN_COLUMNS} points")
        xyz = raw.reshape(-1, BIN_COLUMNS)
    else:
        raise DataError(f"{path}: unsupported LiDAR file type '{suffix}' (expected .laz, .npy or .bin)")
    return np.asarray(xyz[:, :3], dtype=np.float64)


def _read_laz(path: Path) -> np.ndarray:
    try:
        import laspy
    except ImportError:
        raise DataError(f"{path}: reading .laz needs laspy with a LAZ backend: install vlga[bench2drive]"
                        ) from None
    try:
        return np.asarray(laspy.read(str(path)).xyz, dtype=np.float64)
    except (laspy.errors.LaspyException, OSError, ValueError) as exc:
        raise DataError(f"{path}: unreadable .laz LiDAR file ({exc})") from None
