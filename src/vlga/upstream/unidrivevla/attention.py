"""Multi-head attention between instances, with an identity connection (the decoder's graph attention)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from einops import rearrange
from torch import Tensor, nn


class InstanceAttention(nn.Module):
    """identity (the query before its positional embedding) + attention(query + pos, key + key_pos, value).

    Packed q/k/v input projection, scale 1/√head_dim; dropout on the attention weights and on the output in
    training (UniDriveVLA: 0.1 each)."""

    def __init__(self, dims: int, num_heads: int, dropout: float):
        super().__init__()
        self.num_heads, self.dropout = num_heads, dropout
        self.attn = _PackedProjections(dims)
        self.out_dropout = nn.Dropout(dropout)

    def forward(self, query: Tensor, value: Tensor, query_pos: Tensor | None = None, key: Tensor | None = None,
                key_pos: Tensor | None = None) -> Tensor:
        """query (B, Nq, D); key defaults to the query (and its position); value (B, Nk, D) -> (B, Nq, D)."""
        if key is None:
            key, key_pos = query, query_pos
        q = query if query_pos is None else query + query_pos
        k = key if key_pos is None else key + key_pos
        w_q, w_k, w_v = self.attn.in_proj_weight.chunk(3)
        b_q, b_k, b_v = self.attn.in_proj_bias.chunk(3)
        heads = [rearrange(F.linear(x, w, bias), "b n (h d) -> b h n d", h=self.num_heads)
                 for x, w, bias in ((q, w_q, b_q), (k, w_k, b_k), (value, w_v, b_v))]
        out = F.scaled_dot_product_attention(*heads, dropout_p=self.dropout if self.training else 0.0)
        return query + self.out_dropout(self.attn.out_proj(rearrange(out, "b h n d -> b n (h d)")))


class _PackedProjections(nn.Module):
    """The parameters of a packed multi-head projection, named as in UniDriveVLA's checkpoints."""

    def __init__(self, dims: int):
        super().__init__()
        self.in_proj_weight = nn.Parameter(torch.empty(3 * dims, dims))
        self.in_proj_bias = nn.Parameter(torch.zeros(3 * dims))
        self.out_proj = nn.Linear(dims, dims)
        nn.init.xavier_uniform_(self.in_proj_weight)
