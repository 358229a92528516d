"""Joint attention backends. Both consume the same token metadata and rules; neither owns mask logic."""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, Literal

import torch
import torch.nn.functional as F
from torch import Tensor

from vlga.mot.mask import TokenMeta, VisibilityRules, dense_mask, flex_block_mask

Backend = Literal["sdpa", "flex"]


@dataclass(frozen=True)
class RowBlock:
    """Query rows [start, stop) attend over keys [0, keys) only: under ``mask`` (B, 1, stop - start, keys)
    bool, or, with no mask, causally (row i sees keys 0 … i) when ``causal``, else every one of those keys."""

    start: int
    stop: int
    keys: int
    mask: Tensor | None
    causal: bool


@dataclass(frozen=True)
class AttentionPlan:
    """A mask built once per forward and shared by every layer (the metadata does not change by layer).
    blocks: the sdpa mask split by query rows (:meth:`split_rows`); None: one call under the whole mask."""

    backend: str
    mask: Any  # (B, 1, Nq, Nk) bool for sdpa, BlockMask for flex
    blocks: tuple[RowBlock, ...] | None = None

    @staticmethod
    def build(backend: str, rules: VisibilityRules, q: TokenMeta, k: TokenMeta, self_offset: int) -> "AttentionPlan":
        if backend == "sdpa":
            return AttentionPlan(backend, dense_mask(rules, q, k, self_offset))
        if backend == "flex":
            return AttentionPlan(backend, flex_block_mask(rules, q, k, self_offset))
        raise ValueError(f"attention_backend: unknown '{backend}' (choose 'sdpa' or 'flex')")

    def split_rows(self, lengths: Sequence[int]) -> AttentionPlan:
        """The sdpa mask split into row blocks of ``lengths`` (the query streams): each attends over the keys
        up to the last one any of its rows sees, without a mask where that part of the mask is all True or
        exactly the causal triangle. The same attention with less work (a causal U skips half its keys; P and
        G, which see everything before them, need no mask), equal up to float summation order. Reads the mask
        on the host (a sync, and not traceable): for eager inference. flex: unchanged (its block mask already
        skips)."""
        if self.backend != "sdpa":
            return self
        blocks, start = [], 0
        for n in lengths:
            rows = self.mask[:, :, start:start + n]
            keys = int(rows.any(dim=(0, 1, 2)).nonzero().max()) + 1  # a row always sees its own key
            rows = rows[..., :keys]
            full = bool(rows.all())
            causal = not full and n == keys and torch.equal(rows, rows.new_ones(n, n).tril().expand_as(rows))
            blocks.append(RowBlock(start, start + n, keys, None if full or causal else rows, causal))
            start += n
        return replace(self, blocks=tuple(blocks))

    def __call__(self, q: Tensor, k: Tensor, v: Tensor) -> Tensor:
        """q (B, H, Nq, Dh), k/v (B, Hkv, Nk, Dh) -> (B, H, Nq, Dh)."""
        # Under autocast RoPE (fp32 tables) promotes q/k while v stays bf16; kernels want one dtype.
        q, k = q.to(v.dtype), k.to(v.dtype)
        gqa = q.shape[1] != k.shape[1]
        if self.blocks is not None:
            return torch.cat([F.scaled_dot_product_attention(
                q[:, :, b.start:b.stop], k[:, :, :b.keys], v[:, :, :b.keys], attn_mask=b.mask, is_causal=b.causal,
                enable_gqa=gqa) for b in self.blocks], dim=2)
        if self.backend == "sdpa":
            return F.scaled_dot_product_attention(q, k, v, attn_mask=self.mask, enable_gqa=gqa)
        return _flex(q.is_cuda)(q, k, v, block_mask=self.mask, enable_gqa=gqa)


@functools.cache
def _flex(cuda: bool):
    """FlexAttention needs torch.compile to generate its fused kernel on GPU; eager elsewhere (CPU tests)."""
    from torch.nn.attention.flex_attention import flex_attention

    return torch.compile(flex_attention, dynamic=False) if cuda else flex_attention
