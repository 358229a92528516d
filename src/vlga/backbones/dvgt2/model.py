"""DVGT-2 geometry backbone: DINOv3 patch tokens refined by 24 x (intra-view, cross-view, cross-frame) blocks.

Layout and math read from the public code, wzzheng/DVGT at commit 51cf3f6d11fdff8bc7e2bbe1a88f71665ccb2236
(dvgt/models/backbones/dvgt2_aggregator.py, dvgt/models/layers/{block,attention,mrope_i,layer_scale,mlp}.py,
dvgt/models/architectures/dvgt2.py), with the encoder from facebookresearch/dinov3 at commit
6876159a11b4df116f30f667f8c9888617df0751 (dinov3/hub/backbones.py: dinov3_vitl16, dinov3/models/
vision_transformer.py, dinov3/layers/). Attribute names equal the published ``aggregator.*`` state dict.

Per image the tokens are [ego-pose x 9, register x 4, patches]. Cross-view attends over the V images of one
frame, cross-frame over the T frames of one view, block-causally in time. Only the inference path is
reproduced: no KV-cache streaming, no gradient checkpointing, no DINOv3 training-time RoPE augmentation.
"""

from __future__ import annotations

from pathlib import Path

import torch
from einops import rearrange, repeat
from torch import Tensor, nn

from vlga import weights
from vlga.backbones.base import GeometryBackbone
from vlga.backbones.dvgt2.block import AggregatorBlock
from vlga.backbones.dvgt2.config import DVGT2_PRESETS, DVGT2Config
from vlga.backbones.dvgt2.encoder import DINOv3Encoder
from vlga.backbones.dvgt2.loader import map_state_dict, read_state_dict
from vlga.backbones.dvgt2.positions import block_causal_mask, mrope_position_ids
from vlga.nn.rope import InterleavedMRoPE

# Token grouping of the three passes, from the (b t v) p layout every pass starts and ends in.
INTRA_VIEW = "(b t v) p d"
CROSS_VIEW = "(b t) (v p) d"
CROSS_FRAME = "(b v) (t p) d"


class DVGT2(GeometryBackbone):
    """images (B, V, 3, H, W) or (B, T, V, 3, H, W) in [0, 1] -> per-patch features (B, [T,] V, H/ps, W/ps,
    feature_dim); the built-in geometry backbone ``dvgt2``."""

    Config = DVGT2Config
    presets = DVGT2_PRESETS

    @classmethod
    def from_file(cls, config: DVGT2Config, path: str | Path, strict: bool = True) -> DVGT2:
        """The published release (or a state dict of this module) on CPU in eval mode, by the key map of
        :mod:`vlga.backbones.dvgt2.loader`. ``strict=False`` tolerates missing and unexpected keys (missing
        ones keep their random init); a shape mismatch always fails."""
        path = Path(path)
        mapped = map_state_dict(read_state_dict(path), path)
        # Build without initialising 1.2 B parameters that the checkpoint overwrites anyway.
        with torch.device("meta"):
            model = cls(config)
        expected = {k: weights.TensorInfo.of(v) for k, v in model.state_dict().items()}
        weights.check({k: weights.TensorInfo.of(v) for k, v in mapped.items()}, expected, str(path), strict=strict)
        model.to_empty(device="cpu")
        if not strict:  # missing tensors keep a fresh initialisation, unexpected ones are dropped
            mapped = {**cls(config).state_dict(), **{k: v for k, v in mapped.items() if k in expected}}
        weights.load(model, mapped, str(path))
        model.reset_buffers()
        return model.eval()

    def __init__(self, config: DVGT2Config):
        super().__init__()
        self.config = config
        self.patch_size = config.patch_size
        self.feature_dim = 3 * config.embed_dim * len(config.feature_layers)
        dim = config.embed_dim
        self.patch_embed = DINOv3Encoder(config)
        for name in ("intra_view_blocks", "cross_view_blocks", "cross_frame_blocks"):
            blocks = (AggregatorBlock(dim, config.num_heads, config.mlp_ratio, config.layerscale_init)
                      for _ in range(config.depth))
            setattr(self, name, nn.ModuleList(blocks))
        self.register_token = nn.Parameter(torch.randn(1, config.num_register_tokens, dim) * 1e-6)
        self.ego_pose_token = nn.Parameter(torch.randn(1, config.num_ego_tokens, dim) * 1e-6)
        self.reset_buffers()

    def reset_buffers(self) -> None:
        """(Re)compute the non-persistent buffers, e.g. after ``to_empty`` from the meta device."""
        c = self.config
        self.rope = InterleavedMRoPE(c.head_dim, c.rope_base, tuple(c.rope_sections))
        self.register_buffer("image_mean", torch.tensor(c.image_mean).view(3, 1, 1), persistent=False)
        self.register_buffer("image_std", torch.tensor(c.image_std).view(3, 1, 1), persistent=False)

    def forward(self, images: Tensor) -> Tensor:
        """images (B, [T,] V, 3, H, W) float in [0, 1] -> features (B, [T,] V, H/ps, W/ps, feature_dim);
        without a time axis the views are one frame."""
        if images.ndim == 5:
            return self.forward(images[:, None])[:, 0]
        b, t, v, h, w = self._grid(images)
        c = self.config
        x = (images - self.image_mean) / self.image_std
        patches = self.patch_embed(rearrange(x, "b t v c hh ww -> (b t v) c hh ww"))
        special = torch.cat((self.ego_pose_token, self.register_token), dim=1).expand(len(patches), -1, -1)
        x = torch.cat((special, patches), dim=1)
        p = x.shape[1]
        intra_rope, view_rope, frame_rope = self._rope_tables(b, t, v, h, w, images.device)
        mask = block_causal_mask(t, p, images.device) if c.causal_time and t > 1 else None
        sizes = {"b": b, "t": t, "v": v}

        wanted = c.feature_layer_indices
        features: dict[int, Tensor] = {}
        for i in range(max(wanted) + 1):
            intra = x = self.intra_view_blocks[i](x, *intra_rope)
            x = self.cross_view_blocks[i](rearrange(x, f"{INTRA_VIEW} -> {CROSS_VIEW}", **sizes), *view_rope)
            view = rearrange(x, f"{CROSS_VIEW} -> {INTRA_VIEW}", **sizes)
            x = rearrange(x, f"{CROSS_VIEW} -> {CROSS_FRAME}", **sizes)
            x = self.cross_frame_blocks[i](x, *frame_rope, mask)
            x = rearrange(x, f"{CROSS_FRAME} -> {INTRA_VIEW}", **sizes)
            if i in wanted:
                features[i] = torch.cat((x, view, intra), dim=-1)[:, c.num_special_tokens :]
        out = torch.cat([features[i] for i in wanted], dim=-1)
        return rearrange(out, "(b t v) (hh ww) f -> b t v hh ww f", **sizes, hh=h)

    def _rope_tables(
        self, b: int, t: int, v: int, h: int, w: int, device: torch.device
    ) -> list[list[Tensor]]:
        """-> [cos, sin] laid out for the intra-view, cross-view and cross-frame passes, float32."""
        ids = mrope_position_ids(t, h, w, self.config.num_special_tokens, device)
        tables = self.rope(rearrange(ids, "a t p -> a 1 (t p)"), torch.float32)
        per_frame = [rearrange(z[0], "(t p) d -> t p d", t=t) for z in tables]
        return [[repeat(z, f"t p d -> {layout}", b=b, v=v) for z in per_frame]
                for layout in (INTRA_VIEW, CROSS_VIEW, CROSS_FRAME)]

    def _grid(self, images: Tensor) -> tuple[int, int, int, int, int]:
        """-> (B, T, V, H/ps, W/ps); raises unless float (B, T, V, 3, H, W) with H, W multiples of ps."""
        if images.ndim != 6 or images.shape[3] != 3:
            raise ValueError(f"DVGT2: expected images (B, V, 3, H, W) or (B, T, V, 3, H, W), got shape "
                             f"{tuple(images.shape)}")
        if not images.is_floating_point():
            raise ValueError(f"DVGT2: expected float images in [0, 1], got {images.dtype}")
        b, t, v, _, height, width = images.shape
        ps = self.patch_size
        if height % ps or width % ps:
            raise ValueError(f"DVGT2: image size {height}x{width} (HxW) is not a multiple of patch size {ps}")
        return b, t, v, height // ps, width // ps


def load_dvgt2(checkpoint_path: str | Path, config: DVGT2Config | None = None, strict: bool = True) -> DVGT2:
    """``DVGT2(config or the full preset)`` with the checkpoint's backbone weights (see ``DVGT2.from_file``)."""
    return DVGT2.from_file(config or DVGT2Config.preset("full"), checkpoint_path, strict)
