"""The decoder's feed-forward block: pre-norm over the 2E concatenation, projected back to E."""

from __future__ import annotations

from torch import Tensor, nn


class AsymmetricFFN(nn.Module):
    """x (…, in_dims) -> identity_fc(LN(x)) + FFN(LN(x)) (…, out_dims): Linear, ReLU, dropout, Linear, dropout."""

    def __init__(self, in_dims: int, out_dims: int, hidden: int, dropout: float):
        super().__init__()
        self.pre_norm = nn.LayerNorm(in_dims)
        self.layers = nn.Sequential(
            nn.Sequential(nn.Linear(in_dims, hidden), nn.ReLU(inplace=True), nn.Dropout(dropout)),
            nn.Linear(hidden, out_dims), nn.Dropout(dropout))
        self.identity_fc = nn.Linear(in_dims, out_dims)

    def forward(self, x: Tensor) -> Tensor:
        x = self.pre_norm(x)
        return self.identity_fc(x) + self.layers(x)
