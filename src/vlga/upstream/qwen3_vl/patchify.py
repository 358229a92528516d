"""On-device image preprocessing into Qwen3-VL's flattened-patch layout (no resizing)."""

from __future__ import annotations

import torch
from einops import repeat
from torch import Tensor

from vlga.upstream.qwen3_vl.config import Qwen3VLVisionConfig


def patchify(images: Tensor, config: Qwen3VLVisionConfig) -> tuple[Tensor, tuple[int, int]]:
    """images (B, V, C, H, W) float in [0, 1] -> patches (B*V, gh*gw, C*T*p*p), patch grid (gh, gw).

    Patches are ordered merge-block by merge-block (each 2×2 block of patches consecutive), each patch is
    (channel, time, row, col) with the single image repeated over the temporal patch, as the checkpoint's
    image processor lays them out.
    """
    if images.ndim != 5:
        raise ValueError(f"images: expected (B, V, C, H, W), got shape {tuple(images.shape)}")
    height, width = images.shape[-2:]
    f, p, m = config.factor, config.patch_size, config.spatial_merge_size
    if height % f or width % f:
        raise ValueError(f"images: {height}x{width} is not a multiple of {f} (patch {p} x merge {m}) on both "
                         "sides; resize before the model")
    if images.shape[2] != config.in_channels:
        raise ValueError(f"images: expected {config.in_channels} channels, got {images.shape[2]}")
    mean = torch.tensor(config.image_mean, device=images.device, dtype=images.dtype).view(-1, 1, 1)
    std = torch.tensor(config.image_std, device=images.device, dtype=images.dtype).view(-1, 1, 1)
    x = (images - mean) / std
    patches = repeat(x, "b v c (bh mh ph) (bw mw pw) -> (b v) (bh bw mh mw) (c t ph pw)",
                     mh=m, mw=m, ph=p, pw=p, t=config.temporal_patch_size)
    return patches, (height // p, width // p)
