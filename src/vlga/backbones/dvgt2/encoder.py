"""DINOv3 ViT patch encoder as DVGT-2 uses it: images -> final-norm patch tokens (``x_norm_patchtokens``).

Layout read from facebookresearch/dinov3@6876159 (hub ``dinov3_vitl16``, LVD1689M: 4 storage tokens, masked
key bias, LayerScale 1e-5, LayerNorm eps 1e-5, axial RoPE base 100). Written here rather than taken from timm:
timm's ``vit_large_patch16_dinov3`` has no qkv bias and its ``_qkvb`` variant splits ``qkv.bias`` into
``q_bias`` / ``v_bias`` and drops ``bias_mask``, ``rope_embed.periods`` and ``mask_token``, so the published
keys do not map by renaming alone; timm also requires torchvision, which this environment does not carry.
"""

from __future__ import annotations

import torch
from einops import rearrange
from torch import Tensor, nn

from vlga.backbones.dvgt2.config import DVGT2Config
from vlga.backbones.dvgt2.encoder_block import EncoderBlock
from vlga.backbones.dvgt2.encoder_rope import AxialRoPE2D


class PatchEmbed(nn.Module):
    """images (N, 3, H, W) -> tokens (N, H/ps * W/ps, D), row-major over the patch grid."""

    def __init__(self, dim: int, patch_size: int):
        super().__init__()
        self.proj = nn.Conv2d(3, dim, kernel_size=patch_size, stride=patch_size)

    def forward(self, images: Tensor) -> Tensor:
        return rearrange(self.proj(images), "n d h w -> n (h w) d")


class DINOv3Encoder(nn.Module):
    """Normalised images (N, 3, H, W) -> patch tokens (N, H/ps * W/ps, D)."""

    def __init__(self, config: DVGT2Config):
        super().__init__()
        enc, dim = config.encoder, config.embed_dim
        self.patch_size = config.patch_size
        self.cls_token = nn.Parameter(torch.randn(1, 1, dim) * 0.02)
        self.storage_tokens = nn.Parameter(torch.randn(1, enc.num_storage_tokens, dim) * 0.02)
        # Only used by DINOv3's masked-image pre-training; held so the published state dict loads strictly.
        # Nothing reads it here, so it could never get a gradient: not trainable.
        self.mask_token = nn.Parameter(torch.zeros(1, dim), requires_grad=False)
        self.patch_embed = PatchEmbed(dim, config.patch_size)
        self.rope_embed = AxialRoPE2D(dim // enc.num_heads, enc.rope_base)
        self.blocks = nn.ModuleList(
            EncoderBlock(dim, enc.num_heads, enc.mlp_ratio, config.encoder_layerscale_init, enc.norm_eps)
            for _ in range(enc.depth)
        )
        self.norm = nn.LayerNorm(dim, eps=enc.norm_eps)

    def forward(self, images: Tensor) -> Tensor:
        h, w = images.shape[-2] // self.patch_size, images.shape[-1] // self.patch_size
        patches = self.patch_embed(images)
        prefix = torch.cat((self.cls_token, self.storage_tokens), dim=1).expand(len(patches), -1, -1)
        x = torch.cat((prefix, patches), dim=1)
        rope = self.rope_embed(h, w)
        for block in self.blocks:
            x = block(x, rope)
        return self.norm(x)[:, prefix.shape[1] :]
