"""Action conditioning (paper App. A): ego status, past trajectory and flow time, each to d_model, summed."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from vlga.conventions.horizon import NUM_COMMANDS
from vlga.nn.time_embedding import sinusoidal_time_embedding


def mlp2(d_in: int, d_hidden: int, d_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(d_in, d_hidden), nn.SiLU(), nn.Linear(d_hidden, d_out))


class ActionConditioning(nn.Module):
    """ego status (v (2) m/s, a (2) m/s², command one-hot (3)) + past positions (S_past, 2) m with their mask
    + t -> one (B, D) vector added to every action token."""

    def __init__(self, hidden_size: int, num_past_steps: int, min_period: float, max_period: float):
        super().__init__()
        self.min_period, self.max_period = min_period, max_period
        self.ego = mlp2(2 + 2 + NUM_COMMANDS, hidden_size, hidden_size)
        self.past = mlp2(3 * num_past_steps, hidden_size, hidden_size)
        self.time = mlp2(hidden_size, hidden_size, hidden_size)

    def forward(
        self, velocity: Tensor, accel: Tensor, command: Tensor, past_m: Tensor, past_mask: Tensor, t: Tensor
    ) -> Tensor:
        """velocity / accel (B, 2), command (B,), past_m (B, S, 2), past_mask (B, S), t (B,) -> (B, D)."""
        ego = torch.cat([velocity, accel, F.one_hot(command.long(), NUM_COMMANDS).to(velocity.dtype)], dim=-1)
        mask = past_mask.to(past_m.dtype)[..., None]
        past = torch.cat([past_m * mask, mask], dim=-1).flatten(1)
        d = self.time[0].in_features
        time = sinusoidal_time_embedding(t, d, self.min_period, self.max_period).to(velocity.dtype)
        return self.ego(ego) + self.past(past) + self.time(time)
