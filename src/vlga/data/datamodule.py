"""LightningDataModule for nuScenes-format data (real nuScenes, or the embedded synthetic demo set)."""

from __future__ import annotations

from pathlib import Path

import lightning as L
import torch
from torch.utils.data import DataLoader

from vlga.data.action_stats import split_action_stats
from vlga.data.collate import collate_samples
from vlga.data.dataset import NuScenesDataset
from vlga.data.prepare import load_prepared
from vlga.data.sample import SampleConfig
from vlga.data.sampler import EpochShuffleSampler
from vlga.data.synth.cache import DEMO_VERSION, cache_dir, demo_root
from vlga.data.tables import NuScenesTables


class NuScenesDataModule(L.LightningDataModule):
    """Train/val loaders over keyframes; images travel as uint8 and become float [0, 1] on the device."""

    def __init__(
        self,
        root: str | None = None,
        version: str = "v1.0-trainval",
        prepared_dir: str | None = None,
        image_size: tuple[int, int] = (96, 192),
        num_sweeps: int = 10,
        batch_size: int = 2,
        num_workers: int = 0,
        persistent_workers: bool = False,
        pin_memory: bool = False,
        max_boxes: int = 64,
        train_split: str = "train",
        val_split: str = "val",
        cache_dir: str | None = None,
        shuffle_seed: int = 0,
    ) -> None:
        """``root=None`` selects the embedded demo set (generated on first use; ``version`` is then ignored).

        ``image_size`` is (H, W); ``cache_dir`` defaults to ``$VLGA_CACHE`` or ``~/.cache/vlga``;
        ``shuffle_seed``: training order is a function of (seed, epoch) only, so resumed runs match.
        """
        super().__init__()
        self.save_hyperparameters()
        self.root, self.version = root, version
        self.prepared_dir = prepared_dir
        self.config = SampleConfig(image_hw=(int(image_size[0]), int(image_size[1])), num_sweeps=num_sweeps)
        self.batch_size, self.num_workers = batch_size, num_workers
        self.persistent_workers = persistent_workers and num_workers > 0
        self.pin_memory = pin_memory
        self.max_boxes = max_boxes
        self.train_split, self.val_split = train_split, val_split
        self.cache_dir = cache_dir
        self.shuffle_seed = shuffle_seed
        self.datasets: dict[str, NuScenesDataset] = {}
        self._resolved: tuple[str, str] | None = None

    def _cache_root(self) -> Path:
        return Path(self.cache_dir) if self.cache_dir else cache_dir()

    def _source(self) -> tuple[str, str]:
        """(root, version) of the raw data: given, the prepared manifest's, or the demo set's."""
        if self._resolved is None:
            if self.prepared_dir is not None:
                manifest = load_prepared(self.prepared_dir)[1]
                self._resolved = (self.root or manifest["root"], manifest["version"])
            elif self.root is None:
                self._resolved = (str(demo_root()), DEMO_VERSION)
            else:
                self._resolved = (self.root, self.version)
        return self._resolved

    def prepare_data(self) -> None:
        self._source()

    def _dataset(self, split: str) -> NuScenesDataset:
        if split not in self.datasets:
            root, version = self._source()
            self.datasets[split] = NuScenesDataset(
                root,
                version,
                split,
                self.config,
                prepared_dir=self.prepared_dir,
                cache_root=self._cache_root(),
                max_boxes=self.max_boxes,
            )
        return self.datasets[split]

    def setup(self, stage: str | None = None) -> None:
        self._dataset(self.train_split if stage in (None, "fit") else self.val_split)
        if stage in (None, "fit", "validate"):
            self._dataset(self.val_split)

    def _loader(self, split: str, shuffle: bool) -> DataLoader:
        dataset = self._dataset(split)
        return DataLoader(
            dataset,
            batch_size=self.batch_size,
            sampler=EpochShuffleSampler(len(dataset), self.shuffle_seed) if shuffle else None,
            num_workers=self.num_workers,
            persistent_workers=self.persistent_workers,
            pin_memory=self.pin_memory,
            collate_fn=collate_samples,
            drop_last=shuffle,
        )

    def train_dataloader(self) -> DataLoader:
        return self._loader(self.train_split, shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader(self.val_split, shuffle=False)

    def test_dataloader(self) -> DataLoader:
        return self._loader(self.val_split, shuffle=False)

    def predict_dataloader(self) -> DataLoader:
        return self._loader(self.val_split, shuffle=False)

    def on_after_batch_transfer(self, batch: dict, dataloader_idx: int) -> dict:
        """uint8 images (B, V, 3, H, W) -> float32 in [0, 1], on whatever device the batch now lives."""
        batch["images"] = batch["images"].to(torch.float32).div_(255.0)
        return batch

    def action_stats(self) -> dict[str, torch.Tensor]:
        """Per-step ego waypoint deltas over the train split -> {"mean": (2,), "std": (2,)} metres (x, y)."""
        root, version = self._source()
        stats = split_action_stats(NuScenesTables(root, version), self.train_split, self.config.fut_steps)
        return {"mean": torch.from_numpy(stats["mean"]), "std": torch.from_numpy(stats["std"])}
