"""Deformable feature aggregation over the cameras (Sparse4D), in plain PyTorch.

Key points are projected into every view; each is sampled bilinearly from every feature level and the samples
are summed with learned weights (softmax over views × levels × points, per channel group), with the
arithmetic of Sparse4D's CUDA op that UniDriveVLA's released models run (:mod:`vlga.nn.multi_view_sampling`).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from vlga.upstream.unidrivevla.blocks import relu_ln_stack
from vlga.nn.multi_view_sampling import project_to_views, sample_views


def lidar_to_image(intrinsics: Tensor, cam_to_lidar: Tensor) -> Tensor:
    """intrinsics (…, 3, 3) at the image size, cam_to_lidar (…, 4, 4) -> LIDAR_TOP -> pixel (…, 4, 4)."""
    k = torch.zeros(*intrinsics.shape[:-2], 4, 4, dtype=intrinsics.dtype, device=intrinsics.device)
    k[..., :3, :3] = intrinsics
    k[..., 3, 3] = 1.0
    return k @ torch.linalg.inv(cam_to_lidar)


class DeformableAggregation(nn.Module):
    """instance feature (B, N, E) + anchor (and its embedding) -> cat(aggregated camera feature, feature)
    (B, N, 2E)."""

    def __init__(self, embed_dims: int, num_groups: int, num_levels: int, num_views: int, keypoints: nn.Module,
                 weight_dropout: float):
        super().__init__()
        self.embed_dims, self.num_groups = embed_dims, num_groups
        self.num_levels, self.num_views = num_levels, num_views
        self.kps_generator = keypoints
        self.num_points = keypoints.num_points
        self.weight_dropout = weight_dropout
        self.camera_encoder = nn.Sequential(*relu_ln_stack(embed_dims, 1, 2, 12))
        self.weights_fc = nn.Linear(embed_dims, num_groups * num_levels * self.num_points)
        self.output_proj = nn.Linear(embed_dims, embed_dims)

    def weights(self, feature: Tensor, anchor_embed: Tensor, projection: Tensor) -> Tensor:
        """-> (B, N, V, levels, K, groups), summing to 1 over (V, levels, K) per group."""
        camera = self.camera_encoder(projection[:, :, :3].flatten(2))  # (B, V, E)
        logits = self.weights_fc((feature + anchor_embed)[:, :, None] + camera[:, None])
        b, n = feature.shape[:2]
        w = logits.reshape(b, n, -1, self.num_groups).softmax(dim=-2)
        w = w.reshape(b, n, self.num_views, self.num_levels, self.num_points, self.num_groups)
        if self.training and self.weight_dropout > 0:
            keep = torch.rand(b, n, self.num_views, 1, self.num_points, 1, device=w.device) > self.weight_dropout
            w = w * keep.to(w.dtype) / (1 - self.weight_dropout)
        return w

    def forward(self, feature: Tensor, anchor: Tensor, anchor_embed: Tensor, maps: Tensor, projection: Tensor,
                image_wh: Tensor) -> Tensor:
        """maps (B, V, levels, E, h, w) from :class:`FeatureFusion`; projection (B, V, 4, 4), image_wh (B, V, 2)."""
        points = self.kps_generator(anchor, feature)  # (B, N, K, 3)
        weights = self.weights(feature, anchor_embed, projection)
        uv = project_to_views(points, projection, image_wh)  # (B, V, N, K, 2)
        aggregated = self.output_proj(sample_views(maps, uv, weights).flatten(2))
        return torch.cat([aggregated, feature], dim=-1)
