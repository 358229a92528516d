"""One expert's share of a MoT layer, named as in Qwen3 checkpoints so a VLM's decoder layers load directly."""

from __future__ import annotations

import torch.nn.functional as F
from einops import rearrange
from torch import Tensor, nn

from vlga.nn.norm import RMSNorm


class SwiGLU(nn.Module):
    def __init__(self, dim: int, hidden: int):
        super().__init__()
        self.gate_proj = nn.Linear(dim, hidden, bias=False)
        self.up_proj = nn.Linear(dim, hidden, bias=False)
        self.down_proj = nn.Linear(hidden, dim, bias=False)

    def forward(self, x: Tensor) -> Tensor:
        return self.down_proj(F.silu(self.gate_proj(x)) * self.up_proj(x))


class AttentionProjections(nn.Module):
    """Q/K/V/O of one expert with optional per-head RMSNorm on q and k (Qwen3)."""

    def __init__(self, dim: int, num_heads: int, num_kv_heads: int, head_dim: int, qk_norm: bool,
                 bias: bool, eps: float):
        super().__init__()
        self.num_heads, self.num_kv_heads, self.head_dim = num_heads, num_kv_heads, head_dim
        self.q_proj = nn.Linear(dim, num_heads * head_dim, bias=bias)
        self.k_proj = nn.Linear(dim, num_kv_heads * head_dim, bias=bias)
        self.v_proj = nn.Linear(dim, num_kv_heads * head_dim, bias=bias)
        self.o_proj = nn.Linear(num_heads * head_dim, dim, bias=False)
        self.q_norm = RMSNorm(head_dim, eps) if qk_norm else nn.Identity()
        self.k_norm = RMSNorm(head_dim, eps) if qk_norm else nn.Identity()

    def qkv(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """x (B, N, D) -> q (B, H, N, Dh), k/v (B, Hkv, N, Dh), before RoPE."""
        q = rearrange(self.q_proj(x), "b n (h d) -> b h n d", d=self.head_dim)
        k = rearrange(self.k_proj(x), "b n (h d) -> b h n d", d=self.head_dim)
        v = rearrange(self.v_proj(x), "b n (h d) -> b h n d", d=self.head_dim)
        return self.q_norm(q), self.k_norm(k), v


class ExpertLayer(nn.Module):
    """One expert's share of a MoT layer: pre-norm + Q/K/V, then O-proj, residual, norm, FFN, residual."""

    def __init__(self, dim: int, ffn: int, num_heads: int, num_kv_heads: int, head_dim: int,
                 qk_norm: bool = True, bias: bool = False, eps: float = 1e-6):
        super().__init__()
        self.input_layernorm = RMSNorm(dim, eps)
        self.self_attn = AttentionProjections(dim, num_heads, num_kv_heads, head_dim, qk_norm, bias, eps)
        self.post_attention_layernorm = RMSNorm(dim, eps)
        self.mlp = SwiGLU(dim, ffn)

    def qkv(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        return self.self_attn.qkv(self.input_layernorm(x))

    def finish(self, x: Tensor, attn: Tensor) -> Tensor:
        """x (B, N, D) residual stream, attn (B, H, N, Dh) joint-attention output for this expert's queries."""
        x = x + self.self_attn.o_proj(rearrange(attn, "b h n d -> b n (h d)"))
        return x + self.mlp(self.post_attention_layernorm(x))
