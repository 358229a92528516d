"""Batch collation: stacks fixed-size fields, pads the per-sample box count M with masks, lists strings."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch

#: A per-sample step before collation: item dict -> item dict.
SampleTransform = Callable[[dict], dict]
#: A step on the collated batch (the policy's processor, e.g. prompt token ids): batch dict -> batch dict.
BatchTransform = Callable[[dict], dict]

#: field -> (axis holding M, padding value).
_PADDED = {
    "gt_boxes": (0, 0.0),
    "gt_labels": (0, 0),
    "gt_instance": (0, -1),
    "gt_fut_boxes": (1, 0.0),
    "gt_fut_boxes_mask": (1, False),
}
_STRINGS = ("sample_token", "scene_token", "scene_description")


def _pad(t: torch.Tensor, axis: int, size: int, value: float) -> torch.Tensor:
    shape = list(t.shape)
    shape[axis] = size - t.shape[axis]
    return torch.cat([t, torch.full(shape, value, dtype=t.dtype)], dim=axis)


def collate_samples(samples: list[dict]) -> dict:
    """List of Dataset items -> batch dict (docs/batch_format.md); adds ``gt_boxes_mask`` (B, M)."""
    if not samples:
        raise ValueError("collate_samples: empty batch")
    m = max(int(s["gt_boxes"].shape[0]) for s in samples)
    batch: dict = {}
    for key in samples[0]:
        if key in _STRINGS:
            batch[key] = [s[key] for s in samples]
        elif key in _PADDED:
            axis, value = _PADDED[key]
            batch[key] = torch.stack([_pad(s[key], axis, m, value) for s in samples])
        else:
            batch[key] = torch.stack([s[key] for s in samples])
    batch["gt_boxes_mask"] = torch.stack([torch.arange(m) < s["gt_boxes"].shape[0] for s in samples])
    return batch


@dataclass(frozen=True)
class Collate:
    """The loaders' ``collate_fn``: ``transforms`` on each item in order, `collate_samples`, then
    ``processor`` on the batch (the policy's prompt tokens).

    A plain object rather than a closure so that worker processes can unpickle it.
    """

    transforms: Sequence[SampleTransform] = ()
    processor: BatchTransform | None = None

    def __call__(self, samples: list[dict]) -> dict:
        for transform in self.transforms:
            samples = [transform(s) for s in samples]
        batch = collate_samples(samples)
        return self.processor(batch) if self.processor is not None else batch
