"""One DINOv3 ViT block: pre-norm attention (masked key bias, 2-D RoPE on patch tokens), then MLP."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from einops import rearrange
from torch import Tensor, nn

from vlga.backbones.dvgt2.layers import LayerScale, Mlp
from vlga.nn.rope import apply_rope


class MaskedKBiasLinear(nn.Linear):
    """Fused qkv projection whose bias is multiplied by ``bias_mask`` (DINOv3 keeps the key bias at zero)."""

    def __init__(self, dim: int):
        super().__init__(dim, 3 * dim)
        mask = torch.ones(3 * dim)
        mask[dim : 2 * dim] = 0
        # Persistent because the published checkpoint stores it (attn.qkv.bias_mask).
        self.register_buffer("bias_mask", mask)

    def forward(self, x: Tensor) -> Tensor:
        return F.linear(x, self.weight, self.bias * self.bias_mask.to(self.bias.dtype))


class EncoderAttention(nn.Module):
    def __init__(self, dim: int, num_heads: int):
        super().__init__()
        self.num_heads = num_heads
        self.qkv = MaskedKBiasLinear(dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: Tensor, rope: tuple[Tensor, Tensor]) -> Tensor:
        """x (B, N, D), rope sin/cos (P, Dh) for the last P tokens -> (B, N, D); the prefix is not rotated."""
        q, k, v = rearrange(self.qkv(x), "b n (three h d) -> three b h n d", three=3, h=self.num_heads)
        q, k = self._rotate(q, rope), self._rotate(k, rope)
        out = F.scaled_dot_product_attention(q, k, v)
        return self.proj(rearrange(out, "b h n d -> b n (h d)"))

    @staticmethod
    def _rotate(x: Tensor, rope: tuple[Tensor, Tensor]) -> Tensor:
        sin, cos = rope
        prefix = x.shape[-2] - sin.shape[0]
        # DINOv3 rotates in the tables' float32 and casts back, so bf16 runs keep the published precision.
        rotated = apply_rope(x[:, :, prefix:].to(sin.dtype), cos[None], sin[None]).to(x.dtype)
        return torch.cat((x[:, :, :prefix], rotated), dim=-2)


class EncoderBlock(nn.Module):
    """x (B, N, D) -> (B, N, D)."""

    def __init__(self, dim: int, num_heads: int, mlp_ratio: float, layerscale_init: float, eps: float):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=eps)
        self.attn = EncoderAttention(dim, num_heads)
        self.ls1 = LayerScale(dim, layerscale_init)
        self.norm2 = nn.LayerNorm(dim, eps=eps)
        self.mlp = Mlp(dim, int(dim * mlp_ratio))
        self.ls2 = LayerScale(dim, layerscale_init)

    def forward(self, x: Tensor, rope: tuple[Tensor, Tensor]) -> Tensor:
        x = x + self.ls1(self.attn(self.norm1(x), rope))
        return x + self.ls2(self.mlp(self.norm2(x)))
