"""Bench2Drive behind the same DataModule interface as nuScenes (collate, device transfer, action stats)."""

from __future__ import annotations

import numpy as np
import torch

from vlga.data.action_stats import waypoint_deltas
from vlga.data.bench2drive.dataset import Bench2DriveDataset
from vlga.data.datamodule import NuScenesDataModule


class Bench2DriveDataModule(NuScenesDataModule):
    """``data: {class_path: vlga.data.bench2drive.datamodule.Bench2DriveDataModule, init_args: {...}}``.

    root: dataset root (per-route folders); split_file: Bench2DriveZoo's train/val route split JSON;
    image_size (H, W); lidar_sweeps: extra past sweeps in the GT pointmap; sample_stride: frames per sample.
    """

    def __init__(self, root: str, split_file: str | None = None, image_size: tuple[int, int] = (544, 960),
                 lidar_sweeps: int = 0, max_box_distance_m: float = 75.0, sample_stride: int = 1,
                 frame_rate_hz: float = 10.0, batch_size: int = 1, num_workers: int = 0,
                 persistent_workers: bool = False, pin_memory: bool = False, train_split: str = "train",
                 val_split: str = "val", shuffle_seed: int = 0) -> None:
        super().__init__(root=root, image_size=image_size, batch_size=batch_size, num_workers=num_workers,
                         persistent_workers=persistent_workers, pin_memory=pin_memory, train_split=train_split,
                         val_split=val_split, shuffle_seed=shuffle_seed)
        self.dataset_args = dict(image_size=tuple(image_size), split_file=split_file, lidar_sweeps=lidar_sweeps,
                                 max_box_distance_m=max_box_distance_m, sample_stride=sample_stride,
                                 frame_rate_hz=frame_rate_hz)

    def prepare_data(self) -> None:
        pass

    def _dataset(self, split: str) -> Bench2DriveDataset:
        if split not in self.datasets:
            self.datasets[split] = Bench2DriveDataset(self.root, split, **self.dataset_args)
        return self.datasets[split]

    def action_stats(self) -> dict[str, torch.Tensor]:
        """Per-step ego waypoint deltas over the train routes -> {"mean": (2,), "std": (2,)} metres."""
        ds = self._dataset(self.train_split)
        deltas = [waypoint_deltas(*ds.future_trajectory(i)) for i in range(len(ds))]
        all_deltas = np.concatenate(deltas) if deltas else np.zeros((0, 2))
        if len(all_deltas) < 2:
            raise ValueError(f"{self.root}: fewer than 2 future waypoint deltas in split '{self.train_split}'")
        return {"mean": torch.from_numpy(all_deltas.mean(0).astype(np.float32)),
                "std": torch.from_numpy(all_deltas.std(0).astype(np.float32))}
