"""Refinement heads of the decoder: each layer's box / polyline update, class scores and ego status."""

from __future__ import annotations

import torch
from einops import rearrange
from torch import Tensor, nn

from vlga.upstream.unidrivevla.anchors import BOX_DIM, COS, SIN, VX, H, W, X, Z
from vlga.upstream.unidrivevla.blocks import Scale, relu_ln_stack


def _branch(width: int, out_dim: int) -> nn.Sequential:
    return nn.Sequential(*relu_ln_stack(width, 1, 2), nn.Linear(width, out_dim))


def _plain_mlp(width: int, out_dim: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(width, width), nn.ReLU(), nn.Linear(width, width), nn.ReLU(),
                         nn.Linear(width, out_dim))


class BoxRefinement(nn.Module):
    """Residual update of position, size and yaw, velocity from the displacement over ``time_interval``;
    classes from the feature, quality (centreness, yawness) from feature + anchor embedding."""

    def __init__(self, embed_dims: int, num_classes: int):
        super().__init__()
        self.layers = nn.Sequential(*relu_ln_stack(embed_dims, 2, 2), nn.Linear(embed_dims, BOX_DIM),
                                    Scale(BOX_DIM))
        self.cls_layers = _branch(embed_dims, num_classes)
        self.quality_layers = _branch(embed_dims, 2)

    def forward(self, feature: Tensor, anchor: Tensor, anchor_embed: Tensor, time_interval: float
                ) -> tuple[Tensor, Tensor, Tensor]:
        """-> anchor (B, N, 11), class logits (B, N, C), quality (B, N, 2)."""
        joint = feature + anchor_embed
        out = self.layers(joint)
        # Clamped residuals (UniDriveVLA): ±50 m in position, ±3 in log size; the log size then stays in
        # [-2.5, 4] (8 cm – 55 m).
        position = out[..., X:Z + 1].clamp(-50.0, 50.0) + anchor[..., X:Z + 1]
        size = (out[..., W:H + 1].clamp(-3.0, 3.0) + anchor[..., W:H + 1]).clamp(-2.5, 4.0)
        yaw = out[..., SIN:COS + 1] + anchor[..., SIN:COS + 1]
        velocity = out[..., VX:] / time_interval + anchor[..., VX:]
        refined = torch.cat([position, size, yaw, velocity], dim=-1)
        return refined, self.cls_layers(feature), self.quality_layers(joint)


class PointRefinement(nn.Module):
    """Residual update of the polyline; classes from the feature."""

    def __init__(self, embed_dims: int, num_points: int, num_classes: int):
        super().__init__()
        self.layers = nn.Sequential(*relu_ln_stack(embed_dims, 2, 2), nn.Linear(embed_dims, 2 * num_points),
                                    Scale(2 * num_points))
        self.cls_layers = _branch(embed_dims, num_classes)

    def forward(self, feature: Tensor, anchor: Tensor, anchor_embed: Tensor) -> tuple[Tensor, Tensor]:
        """-> polyline (B, N, 2·P), class logits (B, N, C)."""
        return self.layers(feature + anchor_embed) + anchor, self.cls_layers(feature)


class EgoStatusRefinement(nn.Module):
    """Ego status (status_dims) from the ego instance: the leading entries of UniDriveVLA's (vlga.conventions.ego_status)."""

    def __init__(self, embed_dims: int, status_dims: int):
        super().__init__()
        self.plan_status_branch = _plain_mlp(embed_dims, status_dims)

    def forward(self, feature: Tensor, anchor_embed: Tensor) -> Tensor:
        return self.plan_status_branch(feature + anchor_embed)


class MotionRefinement(nn.Module):
    """Per agent and mode: a mode score and a trajectory of ``steps`` displacements (x, y) m."""

    def __init__(self, embed_dims: int, steps: int):
        super().__init__()
        self.steps = steps
        self.motion_cls_branch = _branch(embed_dims, 1)
        self.motion_reg_branch = _plain_mlp(embed_dims, 2 * steps)

    def forward(self, query: Tensor) -> tuple[Tensor, Tensor]:
        """query (B, N, M, E) -> logits (B, N, M), trajectories (B, N, M, T, 2)."""
        trajs = rearrange(self.motion_reg_branch(query), "b n m (t two) -> b n m t two", two=2)
        return self.motion_cls_branch(query).squeeze(-1), trajs
