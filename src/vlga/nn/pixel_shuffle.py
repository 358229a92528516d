"""Space-to-depth on channels-last patch grids and its exact inverse."""

from __future__ import annotations

from einops import rearrange
from torch import Tensor


def unshuffle_grid(x: Tensor, factor: int) -> Tensor:
    """x (..., h, w, C) -> (..., h/f, w/f, f·f·C); channel order (row offset, col offset, C)."""
    h, w = x.shape[-3], x.shape[-2]
    if h % factor or w % factor:
        raise ValueError(f"unshuffle: grid {h}x{w} is not divisible by factor {factor}")
    return rearrange(x, "... (h fh) (w fw) c -> ... h w (fh fw c)", fh=factor, fw=factor)


def shuffle_grid(x: Tensor, factor: int) -> Tensor:
    """x (..., h, w, f·f·C) -> (..., h·f, w·f, C); inverse of :func:`unshuffle_grid`."""
    if x.shape[-1] % (factor * factor):
        raise ValueError(f"shuffle: {x.shape[-1]} channels are not divisible by factor² = {factor * factor}")
    return rearrange(x, "... h w (fh fw c) -> ... (h fh) (w fw) c", fh=factor, fw=factor)
