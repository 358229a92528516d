"""UniDriveVLA's action-token embedding: separate history and status tokens, time fused by concat + MLP."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from vlga.nn.time_embedding import embed_time, time_frequencies


class NormedMLP(nn.Module):
    """fc1, GELU, LayerNorm, fc2 (timm's ``Mlp`` with a norm layer, as UniDriveVLA's status / history MLPs)."""

    def __init__(self, d_in: int, d_hidden: int, d_out: int):
        super().__init__()
        self.fc1 = nn.Linear(d_in, d_hidden)
        self.norm = nn.LayerNorm(d_hidden)
        self.fc2 = nn.Linear(d_hidden, d_out)

    def forward(self, x: Tensor) -> Tensor:
        return self.fc2(self.norm(F.gelu(self.fc1(x))))


class ActionTokens(nn.Module):
    """[history token], status token, one token per noisy action -> (B, S_cond + S, D).

    status: one-hot command ⊕ ego status; history: the flattened past waypoints; action k: MLP(cat(W x_t,k,
    sin/cos(t))), the time embedding over log-spaced periods from min_period to max_period."""

    #: Methods besides ``forward`` that run this module's parameters: planning calls them once per plan and
    #: once per step, so a sharding plan gathers the parameters around them as around ``forward``.
    forward_methods = ("condition_tokens", "action_tokens")

    def __init__(self, hidden_size: int, status_in: int, history_in: int | None, min_period: float,
                 max_period: float):
        super().__init__()
        self.min_period, self.max_period = min_period, max_period
        self.status_mlp = NormedMLP(status_in, hidden_size, hidden_size)
        self.hist_traj_encoder = NormedMLP(history_in, hidden_size, hidden_size) if history_in else None
        self.action_in_proj = nn.Linear(2, hidden_size)
        self.action_time_mlp_in = nn.Linear(2 * hidden_size, hidden_size)
        self.action_time_mlp_out = nn.Linear(hidden_size, hidden_size)

    @property
    def num_condition_tokens(self) -> int:
        return 1 + (self.hist_traj_encoder is not None)

    def condition_tokens(self, status: Tensor, history: Tensor | None) -> Tensor:
        """status (B, status_in), history (B, history_in) or None -> the (B, S_cond, D) [history], status tokens,
        which no sampling step changes."""
        tokens = [self.status_mlp(status)[:, None]]
        if self.hist_traj_encoder is not None:
            tokens.insert(0, self.hist_traj_encoder(history)[:, None])
        return torch.cat(tokens, dim=1)

    def time_frequencies(self, device: torch.device) -> Tensor:
        """(D/2,) float64 frequencies of the time embedding, for :meth:`action_tokens`."""
        return time_frequencies(self.action_in_proj.out_features, self.min_period, self.max_period, device)

    def action_tokens(self, x_t: Tensor, t: Tensor, frequencies: Tensor) -> Tensor:
        """x_t (B, S, 2), t (B,), frequencies from :meth:`time_frequencies` -> (B, S, D)."""
        action = self.action_in_proj(x_t)
        time = embed_time(t, frequencies).to(action.dtype)
        fused = torch.cat([action, time[:, None].expand_as(action)], dim=-1)
        return self.action_time_mlp_out(F.silu(self.action_time_mlp_in(fused)))

    def forward(self, x_t: Tensor, t: Tensor, status: Tensor, history: Tensor | None) -> Tensor:
        """x_t (B, S, 2), t (B,), status (B, status_in), history (B, history_in) or None -> (B, S_cond + S, D)."""
        return torch.cat([self.condition_tokens(status, history),
                          self.action_tokens(x_t, t, self.time_frequencies(x_t.device))], dim=1)
