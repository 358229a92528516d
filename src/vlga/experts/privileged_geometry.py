"""An oracle geometry expert for the ablation (issue #14): G's tokens come from the GT LiDAR pointmap instead of
the geometry backbone's features, so A is offered exact metric 3-D layout. It reads supervision at inference and
is never deployable; it answers whether the task and A can use geometry that G's learned features would carry."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from einops import rearrange
from torch import Tensor, nn

from vlga.experts.geometry import GeometryExpert

#: Scale of the GT points (metres) into the patch encoder: the demo's points lie within ~80 m.
POINT_SCALE_M = 10.0


class PrivilegedGeometryExpert(GeometryExpert):
    """:class:`GeometryExpert` (same config, mask rules, decoder and losses) whose patch features are a trained
    linear map of each patch's GT points (x, y, z in LIDAR_TOP / 10 m, zero where invalid) and validity."""

    reads_gt_pointmap = True

    def __init__(self, config):
        super().__init__(config)
        p = self.backbone.patch_size
        self.point_encoder = nn.Linear(4 * p * p, self.backbone.feature_dim)

    def features(self, batch: Mapping[str, Any], images: Tensor) -> Tensor:
        """batch pointmap (B, V, H, W, 3) m LIDAR_TOP and pointmap_valid (B, V, H, W) -> (B, V, h, w, d_g)."""
        missing = [k for k in ("pointmap", "pointmap_valid") if k not in batch]
        if missing:
            raise KeyError(f"privileged_geometry: the oracle reads the GT pointmap, batch['{missing[0]}'] is missing")
        valid = batch["pointmap_valid"].to(images.dtype)
        if batch["pointmap"].shape[2:4] != images.shape[-2:]:
            raise ValueError(f"privileged_geometry: pointmap {tuple(batch['pointmap'].shape[2:4])} and images "
                             f"{tuple(images.shape[-2:])} differ in size")
        points = torch.cat([batch["pointmap"].to(images.dtype) / POINT_SCALE_M * valid[..., None],
                            valid[..., None]], dim=-1)
        p = self.backbone.patch_size
        patches = rearrange(points, "b v (h ph) (w pw) c -> b v h w (ph pw c)", ph=p, pw=p)
        return self.point_encoder(patches)
