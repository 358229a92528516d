"""Torch Dataset over nuScenes-format keyframes: prepared safetensors, or prepared on the fly and cached."""

from __future__ import annotations

import hashlib
import json
from itertools import pairwise
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from vlga.data.errors import DataError
from vlga.data.images import load_image
from vlga.data.pointmap import densify_pointmap
from vlga.data.prepare import IndexEntry, build_index, load_prepared
from vlga.data.sample import PreparedSample, SampleBuilder, SampleConfig
from vlga.data.store import decode_sample, read_sample, write_sample
from vlga.data.tables import NuScenesTables


def onthefly_cache_dir(cache_root: Path, root: Path, version: str, config: SampleConfig) -> Path:
    """Cache directory of samples built on the fly, keyed by dataset location, version and config."""
    key = hashlib.sha256(f"{root.resolve()}|{version}|{config.to_json()}".encode()).hexdigest()[:16]
    return cache_root / "prepared" / f"{version}-{key}"


class NuScenesDataset(Dataset):
    """Keyframes of one split -> dicts in the layout of docs/batch_format.md (without the batch dim).

    With ``prepared_dir`` the per-sample files of `vlga prepare` are read (checksums verified); otherwise
    samples are built from the raw tables on first access and cached under ``cache_root``.
    """

    def __init__(
        self,
        root: str | Path | None,
        version: str,
        split: str,
        config: SampleConfig,
        prepared_dir: str | Path | None = None,
        cache_root: str | Path | None = None,
        max_boxes: int | None = None,
        verify_checksums: bool = True,
    ) -> None:
        self.config = config
        self.max_boxes = max_boxes
        self.verify = verify_checksums
        self.prepared_dir = Path(prepared_dir) if prepared_dir is not None else None
        self._builder: SampleBuilder | None = None
        if self.prepared_dir is not None:
            entries, manifest = load_prepared(self.prepared_dir)
            prepared_config = manifest["config"]
            wanted = json.loads(config.to_json())
            if prepared_config != wanted:
                diff = sorted(k for k in wanted if prepared_config.get(k) != wanted[k])
                raise DataError(
                    f"{self.prepared_dir / 'manifest.json'}: prepared with a different config "
                    f"({', '.join(f'{k}={prepared_config.get(k)}' for k in diff)}); re-run vlga prepare"
                )
            self.root = Path(root) if root is not None else Path(manifest["root"])
            self.entries = [e for e in entries if e.split == split]
            self.checksums: dict[str, str] = manifest["sha256"]
            if not self.entries:
                raise DataError(f"{self.prepared_dir / 'index.json'}: no samples in split {split!r}")
        else:
            if root is None or cache_root is None:
                raise DataError("NuScenesDataset: root and cache_root are required without prepared_dir")
            self.root = Path(root)
            tables = NuScenesTables(root, version)
            self._builder = SampleBuilder(tables, config)
            self.cache = onthefly_cache_dir(Path(cache_root), self.root, version, config)
            self.entries = build_index(tables, [split])
            if not self.entries:
                raise DataError(f"{self.root / version}: split {split!r} has no keyframes")

    def __len__(self) -> int:
        return len(self.entries)

    def load_prepared_sample(self, i: int) -> PreparedSample:
        """The stored (sparse) sample ``i``, building and caching it first when running on the fly."""
        entry: IndexEntry = self.entries[i]
        if self.prepared_dir is not None:
            return read_sample(
                self.prepared_dir / entry.file, self.checksums[entry.file] if self.verify else None
            )
        path = self.cache / entry.file
        if path.exists():
            cached = decode_sample(path.read_bytes(), path)
            if cached.meta.get("config") == self.config.to_json():
                return cached
        assert self._builder is not None
        sample = self._builder.build(entry.sample_token)
        sample.meta["config"] = self.config.to_json()
        write_sample(path, sample)
        return sample

    def __getitem__(self, i: int) -> dict:
        sample = self.load_prepared_sample(i)
        a, hw = sample.arrays, self.config.image_hw
        files = json.loads(sample.meta["image_files"])
        native = json.loads(sample.meta["image_native_hw"])
        images = np.stack([load_image(self.root / f, tuple(n), hw) for f, n in zip(files, native)])
        offsets = a["pointmap_offsets"]
        dense = [
            densify_pointmap(a["pointmap_index"][lo:hi], a["pointmap_xyz"][lo:hi], hw)
            for lo, hi in pairwise(offsets)
        ]
        out = {
            "images": torch.from_numpy(images),
            "pointmap": torch.from_numpy(np.stack([d[0] for d in dense])),
            "pointmap_valid": torch.from_numpy(np.stack([d[1] for d in dense])),
            "sample_token": sample.meta["sample_token"],
            "scene_token": sample.meta["scene_token"],
        }
        keep = self._box_subset(a["gt_boxes"])
        for key in (
            "intrinsics",
            "cam_to_lidar",
            "ego_fut_traj",
            "ego_fut_mask",
            "ego_past_traj",
            "ego_past_mask",
            "ego_velocity",
            "ego_accel",
            "ego_yaw_rate",
            "command",
            "occupancy",
        ):
            out[key] = torch.from_numpy(np.array(a[key]))
        for key in ("gt_boxes", "gt_labels", "gt_instance"):
            out[key] = torch.from_numpy(np.ascontiguousarray(a[key][keep]))
        for key in ("gt_fut_boxes", "gt_fut_boxes_mask"):
            out[key] = torch.from_numpy(np.ascontiguousarray(a[key][:, keep]))
        return out

    def _box_subset(self, boxes: np.ndarray) -> np.ndarray:
        """Indices of the boxes kept: all, or the ``max_boxes`` nearest in BEV, in their stored order."""
        if self.max_boxes is None or len(boxes) <= self.max_boxes:
            return np.arange(len(boxes))
        nearest = np.argsort(np.hypot(boxes[:, 0], boxes[:, 1]), kind="stable")[: self.max_boxes]
        return np.sort(nearest)
