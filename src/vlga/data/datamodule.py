"""LightningDataModule for nuScenes-format data (real nuScenes, or the embedded synthetic demo set)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from vlga.data.dataset import NuScenesDataset
from vlga.data.prepare import load_prepared
from vlga.data.sample import SampleConfig
from vlga.data.sample_datamodule import SampleDataModule
from vlga.data.synth.cache import DEMO_VERSION, cache_dir, demo_root
from vlga.data.synth.writer import synth_config


class NuScenesDataModule(SampleDataModule):
    """``data: {root: ..., version: ..., ...}``: the keyframes of a nuScenes-format dataset."""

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
        past_gnss_noise_deg: float = 0.0,
        synth: dict[str, Any] | None = None,
        collision_categories: list[str] | None = None,
    ) -> None:
        """``root=None`` selects the embedded demo set (generated on first use; ``version`` is then ignored).

        ``image_size`` is (H, W); ``cache_dir`` defaults to ``$VLGA_CACHE`` or ``~/.cache/vlga``; ``synth``:
        fields of :class:`vlga.data.synth.SynthConfig` for the demo set (its size, kinds, obstacle geometry);
        ``collision_categories``: :attr:`vlga.data.sample.SampleConfig.collision_categories` (None: none, UniAD's
        protocol; the positive-control world's overlay sets ``[movable_object.debris]``).
        """
        super().__init__(batch_size, num_workers, persistent_workers, pin_memory, train_split, val_split,
                         shuffle_seed, past_gnss_noise_deg)
        self.save_hyperparameters()
        self.root, self.version = root, version
        self.prepared_dir = prepared_dir
        self.config = SampleConfig(image_hw=(int(image_size[0]), int(image_size[1])), num_sweeps=num_sweeps,
                                   collision_categories=tuple(collision_categories or ()))
        self.max_boxes = max_boxes
        self.cache_dir = cache_dir
        self._resolved: tuple[str, str] | None = None
        self.synth = synth_config(synth)

    def _cache_root(self) -> Path:
        return Path(self.cache_dir) if self.cache_dir else cache_dir()

    def _root_and_version(self) -> tuple[str, str]:
        """(root, version) of the raw data: given, the prepared manifest's, or the demo set's."""
        if self._resolved is None:
            if self.prepared_dir is not None:
                manifest = load_prepared(self.prepared_dir)[1]
                self._resolved = (self.root or manifest["root"], manifest["version"])
            elif self.root is None:
                self._resolved = (str(demo_root(self.synth)), DEMO_VERSION)
            else:
                self._resolved = (self.root, self.version)
        return self._resolved

    def prepare_data(self) -> None:
        self._root_and_version()

    def make_dataset(self, split: str) -> NuScenesDataset:
        root, version = self._root_and_version()
        return NuScenesDataset(
            root,
            version,
            split,
            self.config,
            prepared_dir=self.prepared_dir,
            cache_root=self._cache_root(),
            max_boxes=self.max_boxes,
        )
