"""The VLM's raw vision levels, projected to the decoder width and fused across levels (UniDriveVLA)."""

from __future__ import annotations

import torch
from einops import rearrange
from torch import Tensor, nn


class FeatureFusion(nn.Module):
    """Raw vision levels (B, V, levels, gh·gw, C) in merge-block order -> fused maps (B, V, levels, E, gh, gw).

    Each level is projected by its own linear layer; fused level i is the weighted sum of all projected levels,
    with weights softmax(linear(mean of level i over the map)) per view."""

    def __init__(self, vision_dim: int, embed_dims: int, num_levels: int):
        super().__init__()
        self.feature_proj = nn.ModuleList(nn.Linear(vision_dim, embed_dims) for _ in range(num_levels))
        self.fusion_weights = nn.ModuleList(nn.Linear(embed_dims, num_levels) for _ in range(num_levels))

    def forward(self, levels: Tensor, grid: tuple[int, int], merge: int) -> Tensor:
        maps = torch.stack([
            rearrange(proj(levels[:, :, i]), "b v (bh bw mh mw) e -> b v e (bh mh) (bw mw)", bh=grid[0] // merge,
                      mh=merge, mw=merge)
            for i, proj in enumerate(self.feature_proj)], dim=2)  # (B, V, L, E, gh, gw)
        fused = []
        for i, weigh in enumerate(self.fusion_weights):
            w = weigh(maps[:, :, i].mean(dim=(-2, -1))).softmax(-1)  # (B, V, L)
            fused.append(torch.einsum("bvl,bvlehw->bvehw", w, maps))
        return torch.stack(fused, dim=2)
