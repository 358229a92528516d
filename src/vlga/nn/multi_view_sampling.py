"""Deformable sampling of 3-D key points from multi-view, multi-level feature maps (Sparse4D's aggregation
op), in plain PyTorch: ``grid_sample`` per level, no compiled kernel.

The arithmetic is that of Sparse4D's CUDA op: bilinear at ``u · size − 0.5`` with zero outside the map, and
points outside the open image rectangle dropped. (Sparse4D's own grid_sample fallback keeps those, which
differs within half a feature pixel outside the border.)
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from einops import rearrange
from torch import Tensor


def project_to_views(points: Tensor, projection: Tensor, image_wh: Tensor) -> Tensor:
    """points (B, N, K, 3) in the projection's source frame, projection (B, V, 4, 4) to pixels, image_wh
    (B, V, 2) -> (B, V, N, K, 2) in image fractions (0 … 1 across the image); depth clamped at 1e-5."""
    homogeneous = torch.cat([points, torch.ones_like(points[..., :1])], dim=-1)
    cam = torch.einsum("bvij,bnkj->bvnki", projection, homogeneous)
    return cam[..., :2] / cam[..., 2:3].clamp(min=1e-5) / image_wh[:, :, None, None]


def sample_views(maps: Tensor, uv: Tensor, weights: Tensor) -> Tensor:
    """maps (B, V, L, G·C, h, w), uv (B, V, N, K, 2) image fractions, weights (B, N, V, L, K, G) ->
    (B, N, G, C): per group, the weighted sum of bilinear samples over views, levels and key points, where
    a point outside a view's open image rectangle contributes nothing to that view."""
    num_views, num_levels, groups = maps.shape[1], maps.shape[2], weights.shape[-1]
    inside = ((uv > 0) & (uv < 1)).all(-1)
    grid = rearrange(uv * 2 - 1, "b v n k two -> (b v) n k two")
    weights = weights * rearrange(inside, "b v n k -> b n v 1 k 1").to(weights.dtype)
    out = maps.new_zeros(weights.shape[0], weights.shape[1], groups, maps.shape[3] // groups)
    for level in range(num_levels):
        sampled = F.grid_sample(maps[:, :, level].flatten(0, 1), grid, mode="bilinear", padding_mode="zeros",
                                align_corners=False)  # (B·V, G·C, N, K)
        sampled = rearrange(sampled, "(b v) (g c) n k -> b v g c n k", v=num_views, g=groups)
        out = out + torch.einsum("bnvkg,bvgcnk->bngc", weights[:, :, :, level], sampled)
    return out
