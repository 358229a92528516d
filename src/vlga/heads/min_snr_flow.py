"""UniDriveVLA's planning loss: Min-SNR-weighted flow matching plus a waypoint loss in metres."""

from __future__ import annotations

import torch
from torch import Tensor


def min_snr_weight(t: Tensor, gamma: float) -> Tensor:
    """(B,) -> (B,): min(SNR, γ) / SNR with SNR = (1 − t)² / t² (t = 1 is noise)."""
    snr = (1 - t) ** 2 / (t ** 2 + 1e-8)
    return torch.clamp(snr, max=gamma) / (snr + 1e-8)


def masked_mean(values: Tensor, mask: Tensor) -> Tensor:
    """values (B, S, K), mask (B, S) -> sum over masked-in steps / (their count · K), the count at least 1."""
    m = mask.to(values.dtype)[..., None]
    return (values * m).sum() / (m.sum().clamp(min=1.0) * values.shape[-1])


def windowed_cumsum(deltas: Tensor, window: int) -> Tensor:
    """(B, S, 2) -> (B, S, 2) cumulative sum whose gradient reaches only the last ``window`` deltas of each
    prefix (the rest enters detached), so long horizons do not accumulate gradient through the chain."""
    full = deltas.cumsum(dim=-2)
    stale = deltas.detach().cumsum(dim=-2)
    shifted_full, shifted_stale = torch.zeros_like(full), torch.zeros_like(stale)
    shifted_full[..., window:, :] = full[..., :-window, :]
    shifted_stale[..., window:, :] = stale[..., :-window, :]
    return shifted_stale + (full - shifted_full)


def min_snr_flow_loss(velocity: Tensor, x_t: Tensor, t: Tensor, noise: Tensor, actions: Tensor, mask: Tensor,
                      mean: Tensor, std: Tensor, gamma: float, waypoint_weight: float, window: int) -> Tensor:
    """velocity / x_t / noise / actions (B, S, 2) normalised deltas, t (B,), mask (B, S) -> scalar.

    Min-SNR(γ)-weighted MSE to u = ε − a, plus ``waypoint_weight`` × MSE between the waypoints (metres) of
    the one-step estimate x̂₀ = x_t − t·v and of a; means over the masked-in steps."""
    flow = (velocity.float() - (noise - actions).float()).pow(2) * min_snr_weight(t.float(), gamma)[:, None, None]
    loss = masked_mean(flow, mask)
    if waypoint_weight:
        estimate = x_t.float() - t.float()[:, None, None] * velocity.float()
        pred = windowed_cumsum(estimate * std + mean, window)
        target = (actions.float() * std + mean).cumsum(dim=-2)
        loss = loss + waypoint_weight * masked_mean((pred - target).pow(2), mask)
    return loss
