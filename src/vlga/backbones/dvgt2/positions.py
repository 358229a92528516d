"""Token positions of the aggregator: M-RoPE ids (t, h, w) per image and the block-causal time mask."""

from __future__ import annotations

import torch
from einops import repeat
from torch import Tensor


def mrope_position_ids(
    num_frames: int, grid_h: int, grid_w: int, num_special: int, device: torch.device
) -> Tensor:
    """-> ids (3, T, S + h*w) over axes (t, h, w): special tokens at (t, 0, 0), patch (i, j) at (t, i+1, j+1).

    Views share ids: the cross-view pass tells views apart by content only, as in DVGT-2.
    """
    t = torch.arange(num_frames, device=device)
    rows = torch.arange(1, grid_h + 1, device=device)
    cols = torch.arange(1, grid_w + 1, device=device)
    patch_t = repeat(t, "t -> t (h w)", h=grid_h, w=grid_w)
    patch_h = repeat(rows, "h -> t (h w)", t=num_frames, w=grid_w)
    patch_w = repeat(cols, "w -> t (h w)", t=num_frames, h=grid_h)
    special_t = repeat(t, "t -> t s", s=num_special)
    special_hw = torch.zeros_like(special_t)
    return torch.stack(
        (
            torch.cat((special_t, patch_t), dim=1),
            torch.cat((special_hw, patch_h), dim=1),
            torch.cat((special_hw, patch_w), dim=1),
        )
    )


def block_causal_mask(num_frames: int, tokens_per_frame: int, device: torch.device) -> Tensor:
    """-> bool (T*P, T*P), True where a token of frame i may attend to a token of frame j <= i."""
    frames = torch.tril(torch.ones(num_frames, num_frames, dtype=torch.bool, device=device))
    return repeat(frames, "i j -> (i p) (j q)", p=tokens_per_frame, q=tokens_per_frame)
