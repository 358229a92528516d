"""Interleaved multimodal RoPE (Qwen3-VL style); 1-D ids are the special case of three equal axes."""

from __future__ import annotations

import torch
from torch import Tensor


class InterleavedMRoPE(torch.nn.Module):
    """cos/sin tables for position ids (3, B, N) over axes (t, h, w), frequencies interleaved t,h,w,t,h,w,...

    ``sections`` counts rotary frequency pairs per axis; they must sum to head_dim // 2.
    """

    def __init__(self, head_dim: int, theta: float, sections: tuple[int, int, int]):
        super().__init__()
        if head_dim % 2:
            raise ValueError(f"rope: head_dim must be even, got {head_dim}")
        if sum(sections) != head_dim // 2:
            raise ValueError(f"rope: sections {tuple(sections)} must sum to head_dim/2 = {head_dim // 2}")
        self.head_dim = head_dim
        self.sections = tuple(int(s) for s in sections)
        inv_freq = 1.0 / (theta ** (torch.arange(0, head_dim, 2, dtype=torch.float32) / head_dim))
        self.register_buffer("inv_freq", inv_freq, persistent=False)
        # Which position axis drives each frequency: t by default, h at 1,4,7,..., w at 2,5,8,... (bounded
        # by that axis' section), so every axis covers low and high frequencies alike.
        axis = torch.zeros(head_dim // 2, dtype=torch.long)
        for ax, offset in ((1, 1), (2, 2)):
            axis[offset : self.sections[ax] * 3 : 3] = ax
        self.register_buffer("axis", axis, persistent=False)

    def forward(self, position_ids: Tensor, dtype: torch.dtype) -> tuple[Tensor, Tensor]:
        """position_ids (3, B, N) -> cos, sin each (B, N, head_dim)."""
        pos = position_ids.to(torch.float32)
        freqs = pos[..., None] * self.inv_freq  # (3, B, N, head_dim/2)
        idx = self.axis.view(1, 1, 1, -1).expand(1, *freqs.shape[1:])
        freqs = freqs.gather(0, idx).squeeze(0)
        emb = torch.cat((freqs, freqs), dim=-1)
        return emb.cos().to(dtype), emb.sin().to(dtype)


def rotate_half(x: Tensor) -> Tensor:
    x1, x2 = x.chunk(2, dim=-1)
    return torch.cat((-x2, x1), dim=-1)


def apply_rope(x: Tensor, cos: Tensor, sin: Tensor) -> Tensor:
    """x (B, H, N, Dh), cos/sin (B, N, Dh)."""
    cos, sin = cos.unsqueeze(1), sin.unsqueeze(1)
    return x * cos + rotate_half(x) * sin
