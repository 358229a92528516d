"""The Dataset side every source shares: a prepared sample -> a batch-format item (docs/batch_format.md)."""

from __future__ import annotations

import json
from abc import ABC, abstractmethod
from itertools import pairwise
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from vlga.data.images import load_image
from vlga.data.pointmap import densify_pointmap
from vlga.data.sample import PreparedSample

#: Fixed-size arrays copied into the item as they are.
_FIXED = (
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
)
#: Per-agent arrays, agent axis first, then those with the agent axis after the future step.
_PER_AGENT = ("gt_boxes", "gt_labels", "gt_instance")
_PER_STEP_AGENT = ("gt_fut_boxes", "gt_fut_boxes_mask")
#: The stored sparse pointmap, densified into ``pointmap`` and ``pointmap_valid``.
_SPARSE = ("pointmap_index", "pointmap_xyz", "pointmap_offsets")


class SampleDataset(Dataset, ABC):
    """Items without the batch dim: images decoded at ``image_hw`` from under ``image_root``, dense pointmaps,
    at most ``max_boxes`` agents (the nearest in BEV); arrays a source adds beyond the batch format pass
    through.

    Subclasses say how many samples there are and where sample ``i``'s prepared form comes from.
    """

    def __init__(self, image_root: Path, image_hw: tuple[int, int], max_boxes: int | None) -> None:
        self.image_root = Path(image_root)
        self.image_hw = (int(image_hw[0]), int(image_hw[1]))
        self.max_boxes = max_boxes

    @abstractmethod
    def __len__(self) -> int: ...

    @abstractmethod
    def load_prepared_sample(self, i: int) -> PreparedSample:
        """The stored (sparse) form of sample ``i``."""

    def __getitem__(self, i: int) -> dict:
        sample = self.load_prepared_sample(i)
        a, hw = sample.arrays, self.image_hw
        files = json.loads(sample.meta["image_files"])
        native = json.loads(sample.meta["image_native_hw"])
        images = np.stack([load_image(self.image_root / f, tuple(n), hw) for f, n in zip(files, native)])
        dense = [
            densify_pointmap(a["pointmap_index"][lo:hi], a["pointmap_xyz"][lo:hi], hw)
            for lo, hi in pairwise(a["pointmap_offsets"])
        ]
        out = {
            "images": torch.from_numpy(images),
            "pointmap": torch.from_numpy(np.stack([d[0] for d in dense])),
            "pointmap_valid": torch.from_numpy(np.stack([d[1] for d in dense])),
            "sample_token": sample.meta["sample_token"],
            "scene_token": sample.meta["scene_token"],
            # Evaluation breaks metrics down by it (the embedded set's scenario kind); None where unrecorded.
            "scene_description": sample.meta.get("scene_description"),
        }
        keep = self._box_subset(a["gt_boxes"])
        extras = sorted(set(a) - set(_FIXED + _PER_AGENT + _PER_STEP_AGENT + _SPARSE))
        for key in _FIXED + tuple(extras):
            out[key] = torch.from_numpy(np.array(a[key]))
        for key in _PER_AGENT:
            out[key] = torch.from_numpy(np.ascontiguousarray(a[key][keep]))
        for key in _PER_STEP_AGENT:
            out[key] = torch.from_numpy(np.ascontiguousarray(a[key][:, keep]))
        return out

    def _box_subset(self, boxes: np.ndarray) -> np.ndarray:
        """Indices of the boxes kept: all, or the ``max_boxes`` nearest in BEV, in their stored order."""
        if self.max_boxes is None or len(boxes) <= self.max_boxes:
            return np.arange(len(boxes))
        nearest = np.argsort(np.hypot(boxes[:, 0], boxes[:, 1]), kind="stable")[: self.max_boxes]
        return np.sort(nearest)
