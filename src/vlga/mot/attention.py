"""Joint attention backends. Both consume the same token metadata and rules; neither owns mask logic."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, Literal

import torch
import torch.nn.functional as F
from torch import Tensor

from vlga.mot.mask import TokenMeta, VisibilityRules, dense_mask, flex_block_mask

Backend = Literal["sdpa", "flex"]


@dataclass(frozen=True)
class AttentionPlan:
    """A mask built once per forward and shared by every layer (the metadata does not change by layer)."""

    backend: str
    mask: Any  # (B, 1, Nq, Nk) bool for sdpa, BlockMask for flex

    @staticmethod
    def build(backend: str, rules: VisibilityRules, q: TokenMeta, k: TokenMeta, self_offset: int) -> "AttentionPlan":
        if backend == "sdpa":
            return AttentionPlan(backend, dense_mask(rules, q, k, self_offset))
        if backend == "flex":
            return AttentionPlan(backend, flex_block_mask(rules, q, k, self_offset))
        raise ValueError(f"attention_backend: unknown '{backend}' (choose 'sdpa' or 'flex')")

    def __call__(self, q: Tensor, k: Tensor, v: Tensor) -> Tensor:
        """q (B, H, Nq, Dh), k/v (B, Hkv, Nk, Dh) -> (B, H, Nq, Dh)."""
        # Under autocast RoPE (fp32 tables) promotes q/k while v stays bf16; kernels want one dtype.
        q, k = q.to(v.dtype), k.to(v.dtype)
        gqa = q.shape[1] != k.shape[1]
        if self.backend == "sdpa":
            return F.scaled_dot_product_attention(q, k, v, attn_mask=self.mask, enable_gqa=gqa)
        return _flex(q.is_cuda)(q, k, v, block_mask=self.mask, enable_gqa=gqa)


@functools.cache
def _flex(cuda: bool):
    """FlexAttention needs torch.compile to generate its fused kernel on GPU; eager elsewhere (CPU tests)."""
    from torch.nn.attention.flex_attention import flex_attention

    return torch.compile(flex_attention, dynamic=False) if cuda else flex_attention
