"""The LightningDataModule each source specialises: loaders, sampler, collate, float images."""

from __future__ import annotations

from abc import ABC, abstractmethod

import lightning as L
import torch
from torchdata.stateful_dataloader import StatefulDataLoader

from vlga.data.collate import BatchTransform, Collate, SampleTransform
from vlga.data.past_noise import PastGnssNoise
from vlga.data.sample_dataset import SampleDataset
from vlga.data.sampler import EpochShuffleSampler


class SampleDataModule(L.LightningDataModule, ABC):
    """Train/val loaders over a source's splits; images travel as uint8 and become float [0, 1] on the device.

    Subclasses build a split's dataset.
    ``transforms`` (set before the loaders are built) run on every item in the loader workers before
    collation, in order; ``processor`` (the policy's, set by VLGAModule.setup) on each collated batch there.
    ``shuffle_seed``: training order is a function of (seed, epoch) only, so resumed runs match.
    ``past_gnss_noise_deg`` > 0 adds, in the train loader only, the noise a past built from GNSS fixes with
    that σ per latitude / longitude carries (`vlga.data.past_noise.PastGnssNoise`, seeded by ``shuffle_seed``;
    the leaderboard's σ is 5e-6); validation keeps the exact past.
    """

    def __init__(
        self,
        batch_size: int,
        num_workers: int,
        persistent_workers: bool,
        pin_memory: bool,
        train_split: str,
        val_split: str,
        shuffle_seed: int,
        past_gnss_noise_deg: float = 0.0,
    ) -> None:
        super().__init__()
        if past_gnss_noise_deg < 0.0:
            raise ValueError(f"data.past_gnss_noise_deg must be >= 0, got {past_gnss_noise_deg}")
        self.batch_size, self.num_workers = batch_size, num_workers
        self.persistent_workers = persistent_workers and num_workers > 0
        self.pin_memory = pin_memory
        self.train_split, self.val_split = train_split, val_split
        self.shuffle_seed = shuffle_seed
        self.transforms: list[SampleTransform] = []
        self.train_transforms: list[SampleTransform] = (
            [PastGnssNoise(past_gnss_noise_deg, seed=shuffle_seed)] if past_gnss_noise_deg else [])
        self.processor: BatchTransform | None = None
        self.datasets: dict[str, SampleDataset] = {}

    @abstractmethod
    def make_dataset(self, split: str) -> SampleDataset:
        """The dataset of ``split`` (built once per split, then reused)."""

    def _dataset(self, split: str) -> SampleDataset:
        if split not in self.datasets:
            self.datasets[split] = self.make_dataset(split)
        return self.datasets[split]

    def setup(self, stage: str | None = None) -> None:
        self._dataset(self.train_split if stage in (None, "fit") else self.val_split)
        if stage in (None, "fit", "validate"):
            self._dataset(self.val_split)

    def _loader(self, split: str, shuffle: bool) -> StatefulDataLoader:
        """The one loader: stateful, so Lightning's step-level checkpoints hold how far into the epoch the
        loader got and a resumed run continues with the next batch, not the epoch's first."""
        dataset = self._dataset(split)
        transforms = self.transforms + (self.train_transforms if shuffle else [])  # shuffle: the train loader
        return StatefulDataLoader(
            dataset,
            batch_size=self.batch_size,
            sampler=EpochShuffleSampler(len(dataset), self.shuffle_seed) if shuffle else None,
            num_workers=self.num_workers,
            persistent_workers=self.persistent_workers,
            pin_memory=self.pin_memory,
            collate_fn=Collate(tuple(transforms), self.processor),
            drop_last=shuffle,
        )

    def train_dataloader(self) -> StatefulDataLoader:
        return self._loader(self.train_split, shuffle=True)

    def val_dataloader(self) -> StatefulDataLoader:
        return self._loader(self.val_split, shuffle=False)

    def test_dataloader(self) -> StatefulDataLoader:
        return self._loader(self.val_split, shuffle=False)

    def predict_dataloader(self) -> StatefulDataLoader:
        return self._loader(self.val_split, shuffle=False)

    def on_after_batch_transfer(self, batch: dict, dataloader_idx: int) -> dict:
        """uint8 images (B, V, 3, H, W) -> float32 in [0, 1], on whatever device the batch now lives."""
        batch["images"] = batch["images"].to(torch.float32).div_(255.0)
        return batch
