"""Bench2Drive on-disk layout: route folders, per-frame ``anno/NNNNN.json.gz``, camera and LiDAR files.

A route folder is any directory holding an ``anno/`` folder (``<root>/<scenario>/<Town_Route_Weather>/``
in the full release, ``<root>/v1/<name>/`` in the base release). Frames are numbered by the anno file
stem and recorded at 10 Hz.
"""

from __future__ import annotations

import gzip
import json
from pathlib import Path
from typing import Any

import numpy as np

from vlga.data.bench2drive.rig import CAMERA_FOLDERS
from vlga.data.errors import DataError, DataFileNotFoundError

ANNO_SUFFIX = ".json.gz"
#: LiDAR file extensions tried in order: the release ships ``.laz``, converted copies ``.npy``/``.bin``.
LIDAR_SUFFIXES = (".laz", ".npy", ".bin")

Anno = dict[str, Any]


def find_routes(root: Path) -> list[str]:
    """Route folders under ``root`` (paths relative to it, POSIX, sorted); at most two levels deep."""
    if not root.is_dir():
        raise DataFileNotFoundError(f"{root}: Bench2Drive root not found")
    found = [p.parent for p in root.glob("anno") if p.is_dir()]
    found += [p.parent for p in root.glob("*/anno") if p.is_dir()]
    found += [p.parent for p in root.glob("*/*/anno") if p.is_dir()]
    return sorted({p.relative_to(root).as_posix() for p in found})


def route_frames(route_dir: Path) -> list[int]:
    """Frame numbers of a route, ascending, from its ``anno/*.json.gz`` names."""
    frames = []
    for path in (route_dir / "anno").glob(f"*{ANNO_SUFFIX}"):
        stem = path.name[: -len(ANNO_SUFFIX)]
        if not stem.isdigit():
            raise DataError(f"{path}: anno file name is not a frame number")
        frames.append(int(stem))
    if not frames:
        raise DataError(f"{route_dir / 'anno'}: no {ANNO_SUFFIX} files")
    return sorted(frames)


def anno_path(route_dir: Path, frame: int) -> Path:
    return route_dir / "anno" / f"{frame:05d}{ANNO_SUFFIX}"


def camera_path(route_dir: Path, camera: str, frame: int) -> Path:
    return route_dir / "camera" / CAMERA_FOLDERS[camera] / f"{frame:05d}.jpg"


def lidar_path(route_dir: Path, frame: int) -> Path:
    """The frame's LiDAR file, whichever supported extension exists."""
    for suffix in LIDAR_SUFFIXES:
        path = route_dir / "lidar" / f"{frame:05d}{suffix}"
        if path.exists():
            return path
    raise DataFileNotFoundError(f"{route_dir / 'lidar'}: no {frame:05d}{{{','.join(LIDAR_SUFFIXES)}}} file")


def read_anno(path: Path) -> Anno:
    """Decode one gzip-compressed JSON annotation."""
    if not path.exists():
        raise DataFileNotFoundError(f"{path}: anno file not found")
    try:
        with gzip.open(path, "rt", encoding="utf-8") as f:
            anno = json.load(f)
    except (OSError, EOFError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: not a gzip-compressed JSON annotation ({exc})") from None
    if not isinstance(anno, dict):
        raise DataError(f"{path}: annotation is not a JSON object")
    return anno


def field(mapping: Anno, key: str, path: Path, where: str = "") -> Any:
    """``mapping[key]``, or a one-line error naming the file and the field."""
    try:
        return mapping[key]
    except (KeyError, TypeError):
        raise DataError(f"{path}: missing field '{where}{key}'") from None


def matrix(mapping: Anno, key: str, path: Path, where: str = "",
           shape: tuple[int, int] = (4, 4)) -> np.ndarray:
    """A matrix field as float64 of ``shape``, or a one-line error naming the field."""
    value = np.asarray(field(mapping, key, path, where), dtype=np.float64)
    if value.shape != shape:
        raise DataError(f"{path}: field '{where}{key}' has shape {value.shape}, expected {shape}")
    return value


#: Split names of the official file; it lists ``val`` only, and ``train`` is derived from it.
TRAIN, VAL = "train", "val"


def read_split(split_file: Path, split: str, root: Path) -> list[str]:
    """Route folders of ``split`` from a Bench2DriveZoo-style JSON ``{"val": [...], ...}``.

    The official file (``bench2drive_base_train_val_split.json``) lists only ``val``; as in the zoo's
    converter, ``train`` is then every route folder under ``root`` that is not a ``val`` route. A file that
    lists ``train`` itself is read as written.
    """
    if not split_file.exists():
        raise DataFileNotFoundError(f"{split_file}: split file not found")
    try:
        splits = json.loads(split_file.read_text())
    except json.JSONDecodeError as exc:
        raise DataError(f"{split_file}: not JSON ({exc})") from None
    if not isinstance(splits, dict) or not all(isinstance(v, list) for v in splits.values()):
        raise DataError(f"{split_file}: not a JSON object of split name -> list of route folders")
    if split == TRAIN and TRAIN not in splits and VAL in splits:
        val = {str(r).strip("/") for r in splits[VAL]}
        return [r for r in find_routes(root) if r not in val]
    if split not in splits:
        names = ", ".join(sorted(splits)) or "none"
        derived = f"; '{TRAIN}' is derived when '{VAL}' is listed" if split == TRAIN else ""
        raise DataError(f"{split_file}: no split '{split}' (has: {names}{derived})")
    return [str(r).strip("/") for r in splits[split]]
