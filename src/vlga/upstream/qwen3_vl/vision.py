"""Qwen3-VL vision tower: patch embedding, interpolated learned positions, 2-D RoPE blocks, 2×2 merger and
DeepStack mergers. Submodule names follow the checkpoint (``model.visual.*`` maps onto ``visual.*``)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from einops import rearrange
from torch import Tensor, nn

from vlga.upstream.qwen3_vl.config import Qwen3VLVisionConfig
from vlga.nn.rope import rotate_half

_ACTIVATIONS = {"gelu_pytorch_tanh": "tanh", "gelu": "none"}


class PatchEmbed(nn.Module):
    """A Conv3d whose kernel equals its stride, applied as one matmul on already-flattened patches."""

    def __init__(self, config: Qwen3VLVisionConfig):
        super().__init__()
        kernel = (config.temporal_patch_size, config.patch_size, config.patch_size)
        self.proj = nn.Conv3d(config.in_channels, config.hidden_size, kernel, stride=kernel, bias=True)

    def forward(self, patches: Tensor) -> Tensor:
        """patches (I, N, C*T*p*p) -> (I, N, hidden)."""
        return F.linear(patches.to(self.proj.weight.dtype), self.proj.weight.flatten(1), self.proj.bias)


class VisionMLP(nn.Module):
    def __init__(self, config: Qwen3VLVisionConfig):
        super().__init__()
        if config.hidden_act not in _ACTIVATIONS:
            raise ValueError(f"vision.hidden_act '{config.hidden_act}' is not one of {sorted(_ACTIVATIONS)}")
        self.approximate = _ACTIVATIONS[config.hidden_act]
        self.linear_fc1 = nn.Linear(config.hidden_size, config.intermediate_size)
        self.linear_fc2 = nn.Linear(config.intermediate_size, config.hidden_size)

    def forward(self, x: Tensor) -> Tensor:
        return self.linear_fc2(F.gelu(self.linear_fc1(x), approximate=self.approximate))


class VisionAttention(nn.Module):
    def __init__(self, config: Qwen3VLVisionConfig):
        super().__init__()
        self.num_heads = config.num_heads
        self.qkv = nn.Linear(config.hidden_size, 3 * config.hidden_size)
        self.proj = nn.Linear(config.hidden_size, config.hidden_size)

    def forward(self, x: Tensor, cos: Tensor, sin: Tensor) -> Tensor:
        """x (I, N, C), cos/sin (N, Dh) float32; attention stays within each image."""
        q, k, v = rearrange(self.qkv(x), "i n (three h d) -> three i h n d", three=3, h=self.num_heads)
        # Rotation in float32, as the reference does, so bf16 towers match it.
        q, k = ((t.float() * cos + rotate_half(t.float()) * sin).to(v.dtype) for t in (q, k))
        out = F.scaled_dot_product_attention(q, k, v)
        return self.proj(rearrange(out, "i h n d -> i n (h d)"))


class VisionBlock(nn.Module):
    def __init__(self, config: Qwen3VLVisionConfig):
        super().__init__()
        self.norm1 = nn.LayerNorm(config.hidden_size, eps=config.layer_norm_eps)
        self.norm2 = nn.LayerNorm(config.hidden_size, eps=config.layer_norm_eps)
        self.attn = VisionAttention(config)
        self.mlp = VisionMLP(config)

    def forward(self, x: Tensor, cos: Tensor, sin: Tensor) -> Tensor:
        x = x + self.attn(self.norm1(x), cos, sin)
        return x + self.mlp(self.norm2(x))


class PatchMerger(nn.Module):
    """Concatenates each 2×2 block of patches and projects it to the text width; ``postshuffle`` (DeepStack)
    normalises after the concatenation instead of before it."""

    def __init__(self, config: Qwen3VLVisionConfig, postshuffle: bool):
        super().__init__()
        self.unit = config.spatial_merge_size ** 2
        merged = config.hidden_size * self.unit
        self.postshuffle = postshuffle
        self.norm = nn.LayerNorm(merged if postshuffle else config.hidden_size, eps=config.layer_norm_eps)
        self.linear_fc1 = nn.Linear(merged, merged)
        self.linear_fc2 = nn.Linear(merged, config.out_hidden_size)

    def forward(self, x: Tensor) -> Tensor:
        """x (I, N, C) in merge-block order -> (I, N / merge², out_hidden_size)."""
        if self.postshuffle:
            x = self.norm(rearrange(x, "i (n u) c -> i n (u c)", u=self.unit))
        else:
            x = rearrange(self.norm(x), "i (n u) c -> i n (u c)", u=self.unit)
        return self.linear_fc2(F.gelu(self.linear_fc1(x)))


class Qwen3VLVisionTower(nn.Module):
    def __init__(self, config: Qwen3VLVisionConfig):
        super().__init__()
        self.config = config
        self.patch_embed = PatchEmbed(config)
        self.pos_embed = nn.Embedding(config.num_position_embeddings, config.hidden_size)
        self.blocks = nn.ModuleList(VisionBlock(config) for _ in range(config.depth))
        self.merger = PatchMerger(config, postshuffle=False)
        self.deepstack_merger_list = nn.ModuleList(
            PatchMerger(config, postshuffle=True) for _ in config.deepstack_visual_indexes)

    def forward(self, patches: Tensor, grid: tuple[int, int]) -> tuple[Tensor, list[Tensor], list[Tensor]]:
        """patches (I, gh*gw, C*T*p*p) from :func:`patchify` -> tokens (I, n, D), DeepStack [(I, n, D)] with
        n = gh*gw / merge² merged tokens per image in row-major order, and the raw levels [(I, gh*gw, C)]: the
        block outputs before merging at each DeepStack index and after the last block (merge-block order), the
        features UniDriveVLA's perception front end reads."""
        x = self.patch_embed(patches)
        x = x + self._positions(grid).to(x.dtype)
        cos, sin = self._rotary(grid, x.device)
        deepstack, raw = [], []
        for index, block in enumerate(self.blocks):
            x = block(x, cos, sin)
            if index in self.config.deepstack_visual_indexes:
                merger = self.deepstack_merger_list[self.config.deepstack_visual_indexes.index(index)]
                deepstack.append(merger(x))
                raw.append(x)
        return self.merger(x), deepstack, raw + [x]

    def _positions(self, grid: tuple[int, int]) -> Tensor:
        """The square learned table resampled bilinearly (corners aligned) to the patch grid, (gh*gw, C)."""
        side = round(self.config.num_position_embeddings ** 0.5)
        table = rearrange(self.pos_embed.weight, "(h w) c -> 1 c h w", h=side)
        table = F.interpolate(table.float(), size=grid, mode="bilinear", align_corners=True)
        m = self.config.spatial_merge_size
        return rearrange(table, "1 c (bh mh) (bw mw) -> (bh bw mh mw) c", mh=m, mw=m)

    def _rotary(self, grid: tuple[int, int], device: torch.device) -> tuple[Tensor, Tensor]:
        """cos/sin (gh*gw, Dh): the first half of the frequencies follows the patch row, then the column."""
        head_dim = self.config.hidden_size // self.config.num_heads
        quarter = torch.arange(0, head_dim // 2, 2, dtype=torch.float32, device=device)
        inv_freq = 1.0 / (self.config.rope_theta ** (quarter / (head_dim // 2)))
        m = self.config.spatial_merge_size
        axes = torch.meshgrid(torch.arange(grid[0], device=device), torch.arange(grid[1], device=device),
                              indexing="ij")
        rows, cols = (rearrange(t, "(bh mh) (bw mw) -> (bh bw mh mw)", mh=m, mw=m).float() for t in axes)
        freqs = torch.cat((rows[:, None] * inv_freq, cols[:, None] * inv_freq), dim=-1)
        emb = torch.cat((freqs, freqs), dim=-1)
        return emb.cos(), emb.sin()
