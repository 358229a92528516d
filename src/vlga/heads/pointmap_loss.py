"""Confidence-weighted pointmap regression (Pi3 / Kendall-style aleatoric L1) and its supervision targets."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from einops import rearrange
from torch import Tensor

from vlga.nn.rank_mean import mean_over_ranks


def pointmap_loss(
    pred_xyz_m: Tensor, conf_logit: Tensor, gt_xyz_m: Tensor, valid: Tensor, b_floor: float
) -> Tensor:
    """Mean over valid pixels (of every data-parallel rank) of ‖x̂ − x‖₁ / b + log b, b = softplus(c) + b_floor.

    pred_xyz_m / gt_xyz_m (..., 3) metres in one frame; conf_logit (...); valid (...) bool. ‖·‖₁ sums the
    three axes (the norm's definition). The floor keeps the loss bounded below by log(b_floor): without it a
    perfectly fitted pixel could drive b → 0 and the loss → −∞.
    """
    b = F.softplus(conf_logit.float()) + b_floor
    residual_m = (pred_xyz_m.float() - gt_xyz_m.float()).abs().sum(-1)
    per_pixel = residual_m / b + torch.log(b)
    # Under data parallelism each rank divides by the ranks' mean valid count, so the averaged gradients are
    # those of one mean over every rank's valid pixels (a per-rank mean would weight the ranks equally).
    count = mean_over_ranks(valid.sum().float())
    # An all-invalid batch still returns a graph-connected zero so DDP sees every parameter used.
    return torch.where(valid, per_pixel, 0.0).sum() / count.clamp(min=1)


def depth_in_range(gt_xyz_m: Tensor, cam_to_lidar: Tensor, min_depth_m: float, max_depth_m: float) -> Tensor:
    """gt_xyz_m (B, V, H, W, 3) LIDAR_TOP, cam_to_lidar (B, V, 4, 4) -> (B, V, H, W): camera z in range."""
    lidar_to_cam = torch.linalg.inv(cam_to_lidar.float())
    rot, trans = lidar_to_cam[..., :3, :3], lidar_to_cam[..., :3, 3]
    depth_m = torch.einsum("bvj,bvhwj->bvhw", rot[:, :, 2], gt_xyz_m.float()) + trans[:, :, None, None, 2]
    return (depth_m >= min_depth_m) & (depth_m <= max_depth_m)


def pool_targets(gt_xyz_m: Tensor, valid: Tensor, stride: int) -> tuple[Tensor, Tensor]:
    """(B, V, H, W, 3), (B, V, H, W) -> per-cell mean of valid points (B, V, H/s, W/s, 3) and any-valid mask.

    Invalid pixels are excluded from the mean (they hold 0, which would pull points towards the origin).
    """
    if stride == 1:
        return gt_xyz_m, valid
    h, w = valid.shape[-2:]
    if h % stride or w % stride:
        raise ValueError(f"supervision_stride {stride} does not divide the pointmap size {h}x{w}")
    weight = valid.float()
    sums = rearrange(
        gt_xyz_m * weight[..., None], "b v (h sh) (w sw) c -> b v h w (sh sw) c", sh=stride, sw=stride
    ).sum(-2)
    counts = rearrange(weight, "b v (h sh) (w sw) -> b v h w (sh sw)", sh=stride, sw=stride).sum(-1)
    return sums / counts.clamp(min=1)[..., None], counts > 0
