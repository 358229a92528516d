"""Small layers the Sparse4D-style decoder is built from."""

from __future__ import annotations

import torch
from torch import Tensor, nn


def relu_ln_stack(width: int, in_loops: int, out_loops: int, in_dim: int | None = None) -> list[nn.Module]:
    """``out_loops`` × ([Linear, ReLU] × ``in_loops``, LayerNorm): the Sparse4D embedding / branch stack."""
    layers: list[nn.Module] = []
    dim = width if in_dim is None else in_dim
    for _ in range(out_loops):
        for _ in range(in_loops):
            layers += [nn.Linear(dim, width), nn.ReLU(inplace=True)]
            dim = width
        layers.append(nn.LayerNorm(width))
    return layers


class Scale(nn.Module):
    """A learned per-channel factor on a regression output."""

    def __init__(self, channels: int):
        super().__init__()
        self.scale = nn.Parameter(torch.ones(channels))

    def forward(self, x: Tensor) -> Tensor:
        return x * self.scale
