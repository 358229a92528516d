"""Bench2Drive behind the shared DataModule (loaders, collate, device transfer, action stats)."""

from __future__ import annotations

from vlga.data.bench2drive.dataset import Bench2DriveDataset
from vlga.data.sample_datamodule import SampleDataModule


class Bench2DriveDataModule(SampleDataModule):
    """``data: {class_path: vlga.data.bench2drive.datamodule.Bench2DriveDataModule, init_args: {...}}``.

    root: dataset root (per-route folders); split_file: Bench2DriveZoo's route split JSON (relative to root;
    train = every route not in its ``val`` list);
    image_size (H, W); lidar_sweeps: extra past sweeps in the GT pointmap; sample_stride: frames per sample;
    box_visibility: keep only boxes the depth cameras see (the zoo's filter; needs ``camera/depth_*``).
    """

    def __init__(self, root: str, split_file: str | None = None, image_size: tuple[int, int] = (544, 960),
                 lidar_sweeps: int = 0, max_box_distance_m: float = 75.0, sample_stride: int = 1,
                 frame_rate_hz: float = 10.0, batch_size: int = 1, num_workers: int = 0,
                 persistent_workers: bool = False, pin_memory: bool = False, train_split: str = "train",
                 val_split: str = "val", shuffle_seed: int = 0, box_visibility: bool = True,
                 past_gnss_noise_deg: float = 0.0) -> None:
        super().__init__(batch_size, num_workers, persistent_workers, pin_memory, train_split, val_split,
                         shuffle_seed, past_gnss_noise_deg)
        self.save_hyperparameters()
        self.root = root
        self.dataset_args = dict(image_size=tuple(image_size), split_file=split_file,
                                 lidar_sweeps=lidar_sweeps, max_box_distance_m=max_box_distance_m,
                                 sample_stride=sample_stride, frame_rate_hz=frame_rate_hz,
                                 box_visibility=box_visibility)

    def make_dataset(self, split: str) -> Bench2DriveDataset:
        return Bench2DriveDataset(self.root, split, **self.dataset_args)
