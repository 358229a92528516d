"""``Bench2DriveDataset``: Bench2Drive route frames as vlga batch-format samples (docs/batch_format.md).

Each (strided) frame of each route of a split is a sample, read by `Bench2DriveSource` and built by the shared
`vlga.data.sample.SampleBuilder`. ``gt_instance`` holds CARLA actor ids, unique within a route; the extra key
``command_b2d`` is the 6-way route command.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from vlga.data.bench2drive.layout import find_routes, read_split
from vlga.data.bench2drive.source import Bench2DriveSource
from vlga.data.errors import DataError
from vlga.data.sample import PreparedSample, SampleBuilder
from vlga.data.sample_dataset import SampleDataset


@dataclass(frozen=True)
class Bench2DriveDatasetConfig:
    """Reader settings.

    ``split_file``: Bench2DriveZoo-style JSON ``{split: [route folder relative to root, ...]}``, a relative
    path being relative to ``root``; the official file lists only ``val``, and ``train`` is then every other
    route under root (`layout.read_split`). When None, ``<root>/splits.json`` is used if present, else only
    ``split="all"`` (every route under root) is valid.
    ``image_size``: (H, W) of ``images``/``pointmap``. ``lidar_sweeps``: earlier sweeps (one per recorded
    frame, motion-compensated) added to the current one for the pointmap. ``sample_stride``: use every n-th
    frame of a route as a sample. ``box_visibility``: keep only the boxes the depth cameras see, by the
    zoo's test (`vlga.data.bench2drive.visibility`).
    """

    root: str
    split: str = "train"
    image_size: tuple[int, int] = (544, 960)
    split_file: str | None = None
    lidar_sweeps: int = 0
    max_box_distance_m: float = 75.0
    sample_stride: int = 1
    frame_rate_hz: float = 10.0
    box_visibility: bool = True


class Bench2DriveDataset(SampleDataset):
    """Bench2Drive frames -> sample dicts of torch tensors with the batch-format keys (no leading B)."""

    def __init__(self, root: str | Path, split: str = "train", image_size: tuple[int, int] = (544, 960),
                 split_file: str | Path | None = None, lidar_sweeps: int = 0,
                 max_box_distance_m: float = 75.0, sample_stride: int = 1,
                 frame_rate_hz: float = 10.0, box_visibility: bool = True) -> None:
        self.cfg = Bench2DriveDatasetConfig(
            str(root), split, (int(image_size[0]), int(image_size[1])),
            None if split_file is None else str(split_file), int(lidar_sweeps), float(max_box_distance_m),
            int(sample_stride), float(frame_rate_hz), bool(box_visibility))
        if self.cfg.sample_stride < 1 or self.cfg.lidar_sweeps < 0:
            raise DataError(f"{root}: sample_stride must be >= 1 and lidar_sweeps >= 0")
        self.root = Path(root)
        self.routes = self._select_routes()
        self.source = Bench2DriveSource(self.root, self.routes, self.cfg.lidar_sweeps,
                                        self.cfg.max_box_distance_m, self.cfg.frame_rate_hz,
                                        self.cfg.box_visibility)
        self.sample_tokens = [self.source.sample_token(route, f) for route in self.routes
                              for f in self.source.frames[route][::self.cfg.sample_stride]]
        self.builder = SampleBuilder(self.source, self.cfg.image_size)
        super().__init__(self.root, self.cfg.image_size, max_boxes=None)

    def _select_routes(self) -> list[str]:
        split_file = self.root / (self.cfg.split_file or "splits.json")
        if self.cfg.split_file or split_file.exists():
            routes = read_split(split_file, self.cfg.split, self.root)
            missing = [r for r in routes if not (self.root / r / "anno").is_dir()]
            if missing:
                raise DataError(f"{split_file}: route '{missing[0]}' of split '{self.cfg.split}' has no "
                                f"{self.root / missing[0] / 'anno'} folder ({len(missing)} missing)")
            return routes
        if self.cfg.split != "all":
            raise DataError(f"{self.root}: no split file (splits.json) for split '{self.cfg.split}'; pass "
                            "split_file or split='all'")
        routes = find_routes(self.root)
        if not routes:
            raise DataError(f"{self.root}: no Bench2Drive route folders (with an anno/ folder) found")
        return routes

    def __len__(self) -> int:
        return len(self.sample_tokens)

    def load_prepared_sample(self, i: int) -> PreparedSample:
        """Sample ``i`` built from its route's files (Bench2Drive samples are not cached)."""
        return self.builder.build(self.sample_tokens[i])
