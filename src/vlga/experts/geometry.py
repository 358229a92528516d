"""Geometry expert G: frozen backbone patch features (DVGT-2 by default) -> unshuffle -> projector -> G tokens
(Sec 3.3, App A). The backbone is any registered :class:`vlga.backbones.GeometryBackbone`."""

from __future__ import annotations

from collections.abc import Mapping
from contextlib import nullcontext
from dataclasses import dataclass, field
from typing import Any

import torch
from einops import rearrange
from torch import Tensor, nn

from vlga import backbones
from vlga.backbones import BackboneSpec
from vlga.conventions.depth import DEPTH_RANGE_M
from vlga.conventions.rig import CAMERAS
from vlga.experts.base import Expert, ExpertConfig, Stream
from vlga.heads.pointmap import PointmapDecoder, PointmapDecoderConfig
from vlga.heads.pointmap_loss import depth_in_range, pointmap_loss, pool_targets
from vlga.nn.pixel_shuffle import unshuffle_grid

REQUEST_POINTMAP = "decode_pointmap"  # batch flag: read() also decodes the pointmap (visualisation)


@dataclass
class GeometryConfig(ExpertConfig):
    """backbone: the registered geometry backbone, its config block and weights file (default: the tiny
    DVGT-2, random, for tests and the demo; the published one is ``{type: dvgt2, config: {preset: full},
    weights: checkpoints/dvgt2.pt}``).
    unshuffle: stride of the space-to-depth on each view's patch grid (2 = App. A's 3,060 tokens; 1 =
    Sec. 3.3's 12,240). projector_hidden_size: width of the 2-layer projector (None: hidden_size).
    num_views: cameras with a learned view embedding (1-D RoPE ids do not say which camera a token came from).
    supervision_stride: 1 = per-pixel loss; s > 1 = GT and mask averaged over s×s pixel cells and the decoder
    upsamples by patch_size·unshuffle/s. Default 1: App. A pixel-shuffles the decoder to pixels, and pooled GT
    averages foreground and background depths at object edges into points in free space.
    b_floor_m: floor on the confidence scale b; 1 cm, below the LiDAR GT's own noise.
    min_depth_m / max_depth_m: camera depths of the GT pixels the loss counts (default the range the data
    writes pointmaps for, :data:`vlga.conventions.depth.DEPTH_RANGE_M`; a narrower range masks more out).
    """

    sees: list[str] = field(default_factory=lambda: ["understanding", "perception"])
    backbone: BackboneSpec = field(default_factory=lambda: BackboneSpec("dvgt2", {"preset": "tiny"}))
    unshuffle: int = 2
    projector_hidden_size: int | None = None
    num_views: int = len(CAMERAS)
    decoder: PointmapDecoderConfig = field(default_factory=PointmapDecoderConfig)
    supervision_stride: int = 1
    b_floor_m: float = 0.01
    min_depth_m: float = DEPTH_RANGE_M[0]
    max_depth_m: float = DEPTH_RANGE_M[1]


class GeometryExpert(Expert):
    Config = GeometryConfig
    frozen_parts = ("backbone",)
    static_parts = ("backbone",)
    training_only_parts = ("pointmap_decoder",)
    loss_names = ("pointmap",)

    def __init__(self, config: GeometryConfig):
        super().__init__(config)
        if config.unshuffle < 1:
            raise ValueError(f"unshuffle must be >= 1, got {config.unshuffle}")
        self.backbone = backbones.build(config.backbone, "config.backbone")
        self.backbone.requires_grad_(False).eval()
        self.stride_px = self.backbone.patch_size * config.unshuffle
        if self.stride_px % config.supervision_stride:
            raise ValueError(
                f"supervision_stride {config.supervision_stride} does not divide the effective "
                f"stride {self.stride_px} (patch_size × unshuffle)"
            )
        d_in = self.backbone.feature_dim * config.unshuffle**2
        d_hidden = config.projector_hidden_size or config.hidden_size
        self.projector = nn.Sequential(
            nn.Linear(d_in, d_hidden), nn.GELU(), nn.Linear(d_hidden, config.hidden_size)
        )
        self.view_embed = nn.Parameter(0.02 * torch.randn(config.num_views, config.hidden_size))
        self.pointmap_decoder = PointmapDecoder(
            config.hidden_size, self.stride_px // config.supervision_stride, config.decoder
        )

    def external_weights(self) -> dict[str, str]:
        return {"backbone": self.config.backbone.weights} if self.config.backbone.weights else {}

    def train(self, mode: bool = True) -> "GeometryExpert":
        super().train(mode)
        self.backbone.eval()  # frozen: its norms/dropout never switch to training behaviour
        return self

    def backbone_features(self, images: Tensor) -> Tensor:
        """images (B, V, 3, H, W) float [0, 1] -> (B, V, H/ps, W/ps, d_g), no grad; bf16 autocast on CUDA."""
        autocast = torch.autocast("cuda", dtype=torch.bfloat16) if images.is_cuda else nullcontext()
        with torch.no_grad(), autocast:
            return self.backbone(images).float()

    def features(self, batch: Mapping[str, Any], images: Tensor) -> Tensor:
        """The per-patch features G's tokens are projected from: the frozen backbone's, (B, V, h, w, d_g)."""
        return self.backbone_features(images)

    def embed(self, batch: Mapping[str, Any], upstream: Mapping[str, Mapping[str, Tensor]]) -> Stream:
        images = batch.get("images")
        if images is None or images.ndim != 5 or not images.is_floating_point():
            got = None if images is None else f"{tuple(images.shape)} {images.dtype}"
            raise ValueError(f"geometry: batch['images'] must be float (B, V, 3, H, W) in [0, 1], got {got}")
        b, v, _, h_px, w_px = images.shape
        if h_px % self.stride_px or w_px % self.stride_px:
            raise ValueError(
                f"geometry: batch['images'] size {h_px}x{w_px} is not divisible by the effective "
                f"stride {self.stride_px} (patch_size × unshuffle)"
            )
        if v > self.config.num_views:
            raise ValueError(
                f"geometry: batch['images'] has {v} views, config num_views is {self.config.num_views}"
            )
        grid = unshuffle_grid(self.features(batch, images), self.config.unshuffle)
        tokens = self.projector(grid.to(self.projector[0].weight.dtype)) + self.view_embed[:v, None, None]
        grid_hw = (grid.shape[2], grid.shape[3])
        tokens = rearrange(tokens, "b v h w d -> b (v h w) d")
        valid = torch.ones(tokens.shape[:2], dtype=torch.bool, device=tokens.device)
        return Stream(tokens, valid, extras={"num_views": v, "grid_hw": grid_hw})

    def decode_pointmap(self, hidden: Tensor, stream: Stream) -> dict[str, Tensor]:
        """hidden (B, N, D) -> pointmap_xyz_m (B, V, H/s, W/s, 3) m LIDAR_TOP and
        pointmap_conf_logit (B, V, H/s, W/s), s = supervision_stride."""
        xyz_m, conf = self.pointmap_decoder(hidden, stream.extras["num_views"], stream.extras["grid_hw"])
        return {"pointmap_xyz_m": xyz_m, "pointmap_conf_logit": conf}

    def read(self, hidden: Tensor, stream: Stream, batch: Mapping[str, Any]) -> dict[str, Tensor]:
        """{"hidden"}; with batch["decode_pointmap"] true also the pointmap (the decoder is training-only)."""
        out = {"hidden": hidden}
        if batch.get(REQUEST_POINTMAP, False):
            out.update(self.decode_pointmap(hidden, stream))
        return out

    def loss(
        self, outputs: Mapping[str, Tensor], stream: Stream, batch: Mapping[str, Any]
    ) -> dict[str, Tensor]:
        missing = [k for k in ("pointmap", "pointmap_valid", "cam_to_lidar") if k not in batch]
        if missing:
            raise KeyError(f"geometry: the pointmap loss needs batch['{missing[0]}']")
        pred = outputs if "pointmap_xyz_m" in outputs else self.decode_pointmap(outputs["hidden"], stream)
        gt_m, valid = self.pointmap_targets(batch)
        if gt_m.shape[:-1] != pred["pointmap_conf_logit"].shape:
            raise ValueError(
                f"geometry: batch['pointmap'] at supervision stride {self.config.supervision_stride} is "
                f"{tuple(gt_m.shape[:-1])}, the decoder gives {tuple(pred['pointmap_conf_logit'].shape)}"
            )
        return {
            "pointmap": pointmap_loss(
                pred["pointmap_xyz_m"], pred["pointmap_conf_logit"], gt_m, valid, self.config.b_floor_m
            )
        }

    def pointmap_targets(self, batch: Mapping[str, Any]) -> tuple[Tensor, Tensor]:
        """What the pointmap loss supervises: batch pointmap (B, V, H, W, 3) m LIDAR_TOP, pointmap_valid and
        cam_to_lidar -> GT (B, V, H/s, W/s, 3) m LIDAR_TOP and its mask (B, V, H/s, W/s) bool: valid pixels
        whose camera depth lies in [min_depth_m, max_depth_m], pooled to the decoder's resolution
        (s = supervision_stride)."""
        c = self.config
        valid = batch["pointmap_valid"].bool() & depth_in_range(
            batch["pointmap"], batch["cam_to_lidar"], c.min_depth_m, c.max_depth_m
        )
        return pool_targets(batch["pointmap"].float(), valid, c.supervision_stride)

    def example_batch(self, batch_size: int, generator: torch.Generator) -> dict[str, Any]:
        """Two views of 2×3 G tokens, GT points about 10 m in front of each camera, half valid."""
        v, h_px, w_px = 2, 2 * self.stride_px, 3 * self.stride_px
        images = torch.rand(batch_size, v, 3, h_px, w_px, generator=generator)
        pointmap = torch.randn(batch_size, v, h_px, w_px, 3, generator=generator)
        pointmap[..., 2] += 10.0  # cameras below are identity: z is the camera depth
        valid = torch.rand(batch_size, v, h_px, w_px, generator=generator) > 0.5
        cam_to_lidar = torch.eye(4).expand(batch_size, v, 4, 4).clone()
        return {
            "images": images,
            "pointmap": pointmap * valid[..., None],
            "pointmap_valid": valid,
            "cam_to_lidar": cam_to_lidar,
        }
