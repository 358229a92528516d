"""Joint attention backends. Both consume the same token metadata and rules; neither owns mask logic."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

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
        gqa = q.shape[1] != k.shape[1]
        if self.backend == "sdpa":
            return F.scaled_dot_product_attention(q, k, v, attn_mask=self.mask, enable_gqa=gqa)
        from torch.nn.attention.flex_attention import flex_attention

        return flex_attention(q, k, v, block_mask=self.mask, enable_gqa=gqa)
