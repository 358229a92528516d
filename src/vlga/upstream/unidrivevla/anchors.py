"""Sparse4D anchors: the 11-d box and the map polyline, their embeddings, defaults and vlga's box layout.

A box anchor is (x, y, z, log w, log l, log h, sin yaw, cos yaw, vx, vy, vz) in LIDAR_TOP metres, w along
the heading (the length axis, as vlga's ``l``); a map anchor is ``map_points`` (x, y) points, flattened.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from vlga.upstream.unidrivevla.blocks import relu_ln_stack

X, Y, Z, W, L, H, SIN, COS, VX = 0, 1, 2, 3, 4, 5, 6, 7, 8
BOX_DIM = 11


class BoxAnchorEncoder(nn.Module):
    """(…, 11) box anchors -> (…, sum(dims)): position, size, yaw and velocity embedded apart, concatenated."""

    def __init__(self, dims: list[int]):
        super().__init__()
        self.pos_fc = nn.Sequential(*relu_ln_stack(dims[0], 1, 4, 3))
        self.size_fc = nn.Sequential(*relu_ln_stack(dims[1], 1, 4, 3))
        self.yaw_fc = nn.Sequential(*relu_ln_stack(dims[2], 1, 4, 2))
        self.vel_fc = nn.Sequential(*relu_ln_stack(dims[3], 1, 4, 3))

    def forward(self, box: Tensor) -> Tensor:
        return torch.cat([self.pos_fc(box[..., X:Z + 1]), self.size_fc(box[..., W:H + 1]),
                          self.yaw_fc(box[..., SIN:COS + 1]), self.vel_fc(box[..., VX:VX + 3])], dim=-1)


class PointAnchorEncoder(nn.Module):
    """(…, 2·P) flattened map polylines -> (…, width)."""

    def __init__(self, width: int, num_points: int):
        super().__init__()
        self.pos_fc = nn.Sequential(*relu_ln_stack(width, 1, 2, 2 * num_points))

    def forward(self, points: Tensor) -> Tensor:
        return self.pos_fc(points)


def default_box_anchors(count: int) -> Tensor:
    """(count, 11) anchors on a square BEV grid over ±40 m, a 4.5 × 1.9 × 1.6 m car at rest, the headings
    spread evenly over the full turn (anchor k at 2πk / count).

    UniDriveVLA starts from k-means anchors of the nuScenes boxes and ships them in its checkpoint; without one,
    a uniform layout is the honest start and training moves the anchors (they are parameters). The headings
    differ because one shared heading feeds the yaw embedding a constant, whose ReLU stack can then die for
    every anchor at once and never train."""
    side = math.ceil(math.sqrt(count))
    axis = torch.linspace(-40.0, 40.0, side)
    grid = torch.stack(torch.meshgrid(axis, axis, indexing="xy"), dim=-1).reshape(-1, 2)[:count]
    anchors = torch.zeros(count, BOX_DIM)
    anchors[:, X:Y + 1] = grid
    anchors[:, Z] = -1.0
    anchors[:, W:H + 1] = torch.tensor([4.5, 1.9, 1.6]).log()
    yaw = torch.arange(count) * (2 * math.pi / count)
    anchors[:, SIN], anchors[:, COS] = yaw.sin(), yaw.cos()
    return anchors


def default_motion_anchors(num_classes: int, modes: int, steps: int, step_m: float = 1.0) -> Tensor:
    """(num_classes, modes, steps, 2) typical trajectories in the agent's frame: mode m a straight line of
    ``step_m`` metres per step at heading 2πm / modes, the same for every class.

    UniDriveVLA ships k-means trajectories per class; without them the modes must still differ, since
    all-zero anchors give the motion embedding one constant input for every agent."""
    yaw = torch.arange(modes) * (2 * math.pi / modes)
    distance = torch.arange(1, steps + 1) * step_m
    xy = torch.stack([yaw.cos(), yaw.sin()], dim=-1)[:, None] * distance[None, :, None]
    return xy.expand(num_classes, -1, -1, -1).clone()


def default_map_anchors(count: int, num_points: int) -> Tensor:
    """(count, 2·P) straight polylines along y, spread over x ∈ ±15 m and y ∈ ±30 m."""
    x = torch.linspace(-15.0, 15.0, count)[:, None].expand(count, num_points)
    y = torch.linspace(-30.0, 30.0, num_points)[None].expand(count, num_points)
    return torch.stack([x, y], dim=-1).reshape(count, 2 * num_points)


def anchors_to_boxes(anchor: Tensor) -> Tensor:
    """(…, 11) anchors -> (…, 9) vlga boxes: x, y, z, w, l, h, yaw of the length axis (from +x, CCW), vx, vy."""
    size = anchor[..., W:H + 1].exp()
    yaw = torch.atan2(anchor[..., SIN], anchor[..., COS])
    return torch.cat([anchor[..., X:Z + 1], size[..., 1:2], size[..., 0:1], size[..., 2:3], yaw[..., None],
                      anchor[..., VX:VX + 2]], dim=-1)
