"""Reader for the official nuScenes JSON table layout (`<root>/<version>/*.json`), without the devkit."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vlga.data.errors import DataError, DataFileNotFoundError
from vlga.data.geometry import make_pose
from vlga.data.splits import OFFICIAL_SPLITS

Record = dict[str, Any]

REQUIRED_TABLES = (
    "scene",
    "sample",
    "sample_data",
    "ego_pose",
    "calibrated_sensor",
    "sensor",
    "sample_annotation",
    "instance",
    "category",
    "log",
)
OPTIONAL_TABLES = ("attribute", "visibility", "map")
#: Extra table (not part of nuScenes) a dataset may ship to override the official scene splits:
#: a JSON object mapping split name -> list of scene names. The synthetic generator writes it.
SPLITS_TABLE = "splits"

_FIELDS: dict[str, tuple[str, ...]] = {
    "scene": ("token", "name", "first_sample_token", "log_token"),
    "sample": ("token", "timestamp", "prev", "next", "scene_token"),
    "sample_data": (
        "token",
        "sample_token",
        "ego_pose_token",
        "calibrated_sensor_token",
        "timestamp",
        "is_key_frame",
        "filename",
        "prev",
        "next",
    ),
    "ego_pose": ("token", "rotation", "translation", "timestamp"),
    "calibrated_sensor": ("token", "sensor_token", "rotation", "translation", "camera_intrinsic"),
    "sensor": ("token", "channel", "modality"),
    "sample_annotation": (
        "token",
        "sample_token",
        "instance_token",
        "translation",
        "size",
        "rotation",
        "prev",
        "next",
    ),
    "instance": ("token", "category_token"),
    "category": ("token", "name"),
    "log": ("token",),
}


#: Numeric fields checked when a table is read: (table, field, length); rotations must also be non-zero.
_VECTORS = (
    ("ego_pose", "translation", 3),
    ("ego_pose", "rotation", 4),
    ("calibrated_sensor", "translation", 3),
    ("calibrated_sensor", "rotation", 4),
    ("sample_annotation", "translation", 3),
    ("sample_annotation", "size", 3),
    ("sample_annotation", "rotation", 4),
)


@dataclass(frozen=True)
class Frame:
    """One sensor reading's poses: sensor -> ego and ego -> global, (4, 4) each, plus time in seconds."""

    sensor_to_ego: np.ndarray
    ego_to_global: np.ndarray
    time_s: float

    @property
    def sensor_to_global(self) -> np.ndarray:
        return self.ego_to_global @ self.sensor_to_ego


class NuScenesTables:
    """All tables of one version, indexed by token, with keyframe/sweep navigation helpers."""

    def __init__(self, root: str | Path, version: str) -> None:
        self.root = Path(root)
        self.version = version
        table_dir = self.root / version
        if not table_dir.is_dir():
            raise DataFileNotFoundError(f"{table_dir}: dataset version directory not found")
        self.tables: dict[str, list[Record]] = {}
        for name in REQUIRED_TABLES:
            self.tables[name] = _load_table(table_dir / f"{name}.json", _FIELDS.get(name, ("token",)))
        for name, field, length in _VECTORS:
            _check_vectors(table_dir / f"{name}.json", self.tables[name], field, length)
        for name in OPTIONAL_TABLES:
            path = table_dir / f"{name}.json"
            self.tables[name] = _load_table(path, ("token",)) if path.exists() else []
        self.by_token = {name: {r["token"]: r for r in rows} for name, rows in self.tables.items()}
        self._split_override = _load_splits(table_dir / f"{SPLITS_TABLE}.json")
        self._channel_of_cs = {
            cs["token"]: self._get("sensor", cs["sensor_token"], f"calibrated_sensor {cs['token']}")[
                "channel"
            ]
            for cs in self.tables["calibrated_sensor"]
        }
        self._keyframe_data: dict[tuple[str, str], Record] = {}
        for sd in self.tables["sample_data"]:
            if sd["is_key_frame"]:
                self._keyframe_data[(sd["sample_token"], self.channel(sd))] = sd
        self._annotations: dict[str, list[Record]] = {}
        for ann in self.tables["sample_annotation"]:
            self._annotations.setdefault(ann["sample_token"], []).append(ann)
        self._category_of_instance = {
            inst["token"]: self._get("category", inst["category_token"], f"instance {inst['token']}")["name"]
            for inst in self.tables["instance"]
        }

    def _get(self, table: str, token: str, referrer: str) -> Record:
        try:
            return self.by_token[table][token]
        except KeyError:
            raise DataError(
                f"{self.root / self.version}/{table}.json: token {token!r} "
                f"referenced by {referrer} does not exist"
            ) from None

    def get(self, table: str, token: str) -> Record:
        """The record of ``table`` with ``token``; a dangling token raises DataError naming the table."""
        return self._get(table, token, "caller")

    def channel(self, sample_data: Record) -> str:
        """Sensor channel (e.g. ``CAM_FRONT``) of a sample_data record."""
        token = sample_data["calibrated_sensor_token"]
        cs = self._get("calibrated_sensor", token, f"sample_data {sample_data['token']}")
        return self._channel_of_cs[cs["token"]]

    def scene_samples(self, scene: Record) -> list[Record]:
        """The scene's keyframe samples in time order, following the ``next`` chain."""
        out, token = [], scene["first_sample_token"]
        while token:
            sample = self._get("sample", token, f"scene {scene['name']}")
            out.append(sample)
            token = sample["next"]
        return out

    def split_names(self) -> list[str]:
        """Splits defined for this dataset (its ``splits.json``, else the official ones of its version)."""
        splits = self._split_override or OFFICIAL_SPLITS.get(self.version) or {}
        return sorted(splits)

    def split_scenes(self, split: str) -> list[Record]:
        """Scenes of ``split`` (``train``/``val``/``test``/``all``) present in this version, by name."""
        scenes = sorted(self.tables["scene"], key=lambda s: s["name"])
        if split == "all":
            return scenes
        splits = self._split_override or OFFICIAL_SPLITS.get(self.version)
        if splits is None or split not in splits:
            known = sorted(splits) if splits else []
            raise DataError(f"split {split!r}: not defined for version {self.version} (known: {known})")
        names = set(splits[split])
        return [s for s in scenes if s["name"] in names]

    def keyframe_data(self, sample: Record, channel: str) -> Record:
        """The keyframe sample_data of ``channel`` for ``sample``."""
        try:
            return self._keyframe_data[(sample["token"], channel)]
        except KeyError:
            raise DataError(f"sample {sample['token']}: has no keyframe {channel} sample_data") from None

    def frame(self, sample_data: Record) -> Frame:
        """Calibration and ego pose of one sample_data record."""
        where = f"sample_data {sample_data['token']}"
        cs = self._get("calibrated_sensor", sample_data["calibrated_sensor_token"], where)
        pose = self._get("ego_pose", sample_data["ego_pose_token"], where)
        return Frame(
            sensor_to_ego=make_pose(cs["rotation"], cs["translation"]),
            ego_to_global=make_pose(pose["rotation"], pose["translation"]),
            time_s=sample_data["timestamp"] * 1e-6,
        )

    def intrinsics(self, sample_data: Record) -> np.ndarray:
        """(3, 3) camera matrix of a camera sample_data at its native resolution."""
        cs = self._get("calibrated_sensor", sample_data["calibrated_sensor_token"], sample_data["token"])
        k = np.asarray(cs["camera_intrinsic"], dtype=np.float64)
        if k.shape != (3, 3):
            raise DataError(f"calibrated_sensor {cs['token']}: camera_intrinsic must be 3x3, got {k.shape}")
        return k

    def previous_sweeps(self, sample_data: Record, count: int) -> list[Record]:
        """Up to ``count`` earlier readings of the same sensor, newest first (fewer at a log's start)."""
        out, token = [], sample_data["prev"]
        while token and len(out) < count:
            record = self._get("sample_data", token, f"sample_data {sample_data['token']}.prev")
            out.append(record)
            token = record["prev"]
        return out

    def annotations(self, sample: Record) -> list[Record]:
        """All sample_annotation records of ``sample``."""
        return self._annotations.get(sample["token"], [])

    def category_of(self, annotation: Record) -> str:
        """Full nuScenes category name of an annotation (via its instance)."""
        try:
            return self._category_of_instance[annotation["instance_token"]]
        except KeyError:
            raise DataError(
                f"sample_annotation {annotation['token']}: instance "
                f"{annotation['instance_token']!r} not in instance.json"
            ) from None

    def path(self, sample_data: Record) -> Path:
        """Absolute path of a sample_data file."""
        return self.root / sample_data["filename"]


def _load_table(path: Path, fields: tuple[str, ...]) -> list[Record]:
    if not path.exists():
        raise DataFileNotFoundError(f"{path}: required nuScenes table is missing")
    try:
        rows = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(rows, list):
        raise DataError(f"{path}: expected a JSON list of records, got {type(rows).__name__}")
    for i, row in enumerate(rows):
        missing = [f for f in fields if not isinstance(row, dict) or f not in row]
        if missing:
            raise DataError(f"{path}: record {i} lacks field '{missing[0]}'")
    return rows


def _check_vectors(path: Path, rows: list[Record], field: str, length: int) -> None:
    """Every row's ``field`` is ``length`` finite numbers (a rotation quaternion also non-zero), or one
    DataError naming the file, the record's token and the field."""
    if not rows:
        return
    try:
        values = np.asarray([r[field] for r in rows], dtype=np.float64)
        bad = ~np.isfinite(values).all(axis=1) if values.shape[1:] == (length,) else None
    except (TypeError, ValueError):
        bad = None
    if bad is None:  # ragged or non-numeric: find the first offender row by row
        bad = np.array([not _is_vector(r[field], length) for r in rows])
    elif field == "rotation":
        bad |= np.linalg.norm(np.nan_to_num(values), axis=1) < 1e-6
    if bad.any():
        row = rows[int(np.argmax(bad))]
        what = "a zero quaternion" if field == "rotation" and _is_vector(row[field], length) else \
            f"not {length} finite numbers"
        raise DataError(f"{path}: record {row['token']!r} field '{field}' = {row[field]!r} is {what}; "
                        f"fix or remove the record")


def _is_vector(value: Any, length: int) -> bool:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return array.shape == (length,) and bool(np.isfinite(array).all())


def _load_splits(path: Path) -> dict[str, list[str]] | None:
    if not path.exists():
        return None
    try:
        splits = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise DataError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(splits, dict) or not all(isinstance(v, list) for v in splits.values()):
        raise DataError(f"{path}: expected an object mapping split name -> list of scene names")
    return splits
