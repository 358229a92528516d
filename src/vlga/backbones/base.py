"""The geometry-backbone interface: a frozen per-patch feature source the geometry expert reads."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import torch
from torch import Tensor, nn

from vlga import weights


class GeometryBackbone(nn.Module, ABC):
    """images -> per-patch features, registered under the ``vlga.backbones`` entry-point group.

    Subclasses set ``Config`` (a dataclass mapped 1:1 onto the YAML block ``backbone.config``), optionally
    ``presets`` (named blocks a config may start from with ``preset: <name>``), and the attributes
    ``patch_size`` (pixels per patch side) and ``feature_dim`` (channels per patch).
    """

    Config: ClassVar[type]
    presets: ClassVar[Mapping[str, Mapping[str, Any]]] = {}
    patch_size: int
    feature_dim: int

    @abstractmethod
    def forward(self, images: Tensor) -> Tensor:
        """images (B, V, 3, H, W) float in [0, 1], H and W multiples of patch_size ->
        features (B, V, H / patch_size, W / patch_size, feature_dim)."""

    @classmethod
    def from_file(cls, config: Any, path: str | Path) -> GeometryBackbone:
        """The backbone with its weights read strictly from ``path`` (a state dict of this module, as
        safetensors or a weights-only torch file); override for a release with its own key layout."""
        model = cls(config)
        weights.load(model, weights.as_tensors(weights.read_file(path), str(path)), str(path))
        return model

    def example_images(self, batch_size: int, generator: torch.Generator) -> Tensor:
        """Two views of 2×3 patches, the smallest valid input; used by the contract tests."""
        shape = (batch_size, 2, 3, 2 * self.patch_size, 3 * self.patch_size)
        return torch.rand(shape, generator=generator)
