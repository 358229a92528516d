"""Dataset over nuScenes-format keyframes: prepared safetensors, or prepared on the fly and cached."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from vlga.data.errors import DataError
from vlga.data.nuscenes_source import nuscenes_builder
from vlga.data.prepare import IndexEntry, build_index, load_prepared
from vlga.data.sample import PreparedSample, SampleBuilder, SampleConfig
from vlga.data.sample_dataset import SampleDataset
from vlga.data.store import decode_sample, read_sample, write_sample
from vlga.data.tables import NuScenesTables


def onthefly_cache_dir(cache_root: Path, root: Path, version: str, config: SampleConfig) -> Path:
    """Cache directory of samples built on the fly, keyed by dataset location, version and config."""
    key = hashlib.sha256(f"{root.resolve()}|{version}|{config.to_json()}".encode()).hexdigest()[:16]
    return cache_root / "prepared" / f"{version}-{key}"


class NuScenesDataset(SampleDataset):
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
            self._builder = nuscenes_builder(tables, config)
            self.cache = onthefly_cache_dir(Path(cache_root), self.root, version, config)
            self.entries = build_index(tables, [split])
            if not self.entries:
                raise DataError(f"{self.root / version}: split {split!r} has no keyframes")
        super().__init__(self.root, config.image_hw, max_boxes)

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
            # A sample cached before scene descriptions were recorded is built again.
            if cached.meta.get("config") == self.config.to_json() and "scene_description" in cached.meta:
                return cached
        assert self._builder is not None
        sample = self._builder.build(entry.sample_token)
        sample.meta["config"] = self.config.to_json()
        write_sample(path, sample)
        return sample
