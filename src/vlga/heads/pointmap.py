"""Dense pointmap decoder: G-stream tokens -> per-pixel xyz (ego LIDAR_TOP, m) and a confidence logit."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from einops import rearrange
from torch import Tensor, nn

from vlga.nn.pixel_shuffle import shuffle_grid

OUT_CHANNELS = 4  # x, y, z in metres and the confidence logit


class EncoderStack(nn.Module):
    """Transformer layers applied in turn, with nn.TransformerEncoder's state-dict keys (``layers.N.*``).

    Each layer is built on its own rather than deep-copied from one as nn.TransformerEncoder does: copying
    a fake tensor breaks shape-only builds (FakeTensorMode), and each layer gets its own initial weights.
    """

    def __init__(self, layers: list[nn.Module]):
        super().__init__()
        self.layers = nn.ModuleList(layers)

    def forward(self, x: Tensor) -> Tensor:
        for layer in self.layers:
            x = layer(x)
        return x


@dataclass
class PointmapDecoderConfig:
    """Paper App. A: 5 layers, 8 heads, FFN ×4, no dropout, 2-layer head of width 256."""

    num_layers: int = 5
    num_heads: int = 8
    ffn_ratio: int = 4
    head_hidden_size: int = 256
    # The head's xyz outputs are in units of this many metres: driving scenes span tens of metres, and a
    # unit-scale head would otherwise spend its early training just growing its output range.
    xyz_scale_m: float = 10.0


def sincos_2d(h: int, w: int, dim: int, device: torch.device) -> Tensor:
    """Fixed 2-D sin/cos position table (h·w, dim), half the channels per axis; any grid size, no weights."""
    if dim % 4:
        raise ValueError(
            f"pointmap decoder: hidden size {dim} must be a multiple of 4 for 2-D sin/cos positions"
        )
    quarter = dim // 4
    freq = torch.exp(-math.log(10_000.0) * torch.arange(quarter, device=device) / quarter)
    rows = torch.arange(h, device=device, dtype=torch.float32)[:, None] * freq
    cols = torch.arange(w, device=device, dtype=torch.float32)[:, None] * freq
    rows = rearrange(torch.cat([rows.sin(), rows.cos()], -1), "h c -> h 1 c").expand(h, w, -1)
    cols = rearrange(torch.cat([cols.sin(), cols.cos()], -1), "w c -> 1 w c").expand(h, w, -1)
    return rearrange(torch.cat([rows, cols], -1), "h w c -> (h w) c")


class PointmapDecoder(nn.Module):
    """Per-view transformer over G tokens, MLP head, pixel-shuffle by ``upsample``.

    Attention runs within each view: the tokens entering it already mixed across views in the G expert's
    bidirectional MoT attention, and per-view attention costs V× less than one sequence over all views
    (12,240 tokens at 1-stride unshuffle would be prohibitive).
    """

    def __init__(self, hidden_size: int, upsample: int, config: PointmapDecoderConfig):
        super().__init__()
        self.upsample = upsample
        self.xyz_scale_m = config.xyz_scale_m
        self.blocks = EncoderStack([
            nn.TransformerEncoderLayer(hidden_size, config.num_heads, config.ffn_ratio * hidden_size, dropout=0.0,
                                       activation="gelu", batch_first=True, norm_first=True)
            for _ in range(config.num_layers)])
        self.norm = nn.LayerNorm(hidden_size)
        self.head = nn.Sequential(
            nn.Linear(hidden_size, config.head_hidden_size),
            nn.GELU(),
            nn.Linear(config.head_hidden_size, OUT_CHANNELS * upsample * upsample),
        )

    def forward(self, tokens: Tensor, num_views: int, grid_hw: tuple[int, int]) -> tuple[Tensor, Tensor]:
        """tokens (B, V·h·w, D) view-major -> xyz (B, V, h·u, w·u, 3) m and conf_logit (B, V, h·u, w·u)."""
        h, w = grid_hw
        x = rearrange(tokens, "b (v n) d -> (b v) n d", v=num_views)
        x = x + sincos_2d(h, w, x.shape[-1], x.device).to(x.dtype)
        x = self.head(self.norm(self.blocks(x)))
        x = shuffle_grid(rearrange(x, "(b v) (h w) c -> b v h w c", v=num_views, h=h), self.upsample)
        return x[..., :3] * self.xyz_scale_m, x[..., 3]
