"""Rectified-flow matching (pi0 convention: t = 1 is noise, t = 0 is data) and its Euler sampler."""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor


def sample_time(batch_size: int, alpha: float, beta: float, t_min: float, device: torch.device) -> Tensor:
    """(B,) t = t_min + (1 − t_min)·τ, τ ~ Beta(alpha, beta); Beta(1.5, 1) leans towards the noisy end."""
    # validate_args would check the parameters' values on the host, a sync inside the training forward.
    beta_dist = torch.distributions.Beta(torch.tensor(alpha), torch.tensor(beta), validate_args=False)
    tau = beta_dist.sample((batch_size,))
    return (t_min + (1.0 - t_min) * tau).to(device)


def interpolate(actions: Tensor, noise: Tensor, t: Tensor) -> Tensor:
    """x_t = t·ε + (1 − t)·a; actions / noise (B, ...), t (B,)."""
    t = t.reshape(-1, *([1] * (actions.ndim - 1)))
    return t * noise + (1 - t) * actions


def training_point(actions: Tensor, alpha: float, beta: float, t_min: float) -> tuple[Tensor, Tensor, Tensor]:
    """actions (B, ...) -> noise ε ~ N(0, I) (drawn first), t (B,) from :func:`sample_time`, x_t."""
    noise = torch.randn_like(actions)
    t = sample_time(actions.shape[0], alpha, beta, t_min, actions.device)
    return noise, t, interpolate(actions, noise, t)


def euler_sample(velocity: Callable[[Tensor, Tensor], Tensor], x_noise: Tensor, num_steps: int) -> Tensor:
    """Integrate dx/dt = velocity(x, t (B,)) from t = 1 to 0: num_steps of x ← x + Δt·v, Δt = −1/num_steps.

    t advances by Δt in x's dtype each step, as UniDriveVLA's (pi0's) sampler does, so a float32 plan evaluates
    the field at the very times theirs does (the time embedding's 4 ms period makes it that sensitive)."""
    if num_steps < 1:
        raise ValueError(f"num_sample_steps must be >= 1, got {num_steps}")
    dt = -1.0 / num_steps
    x = x_noise
    t = torch.ones(x.shape[0], dtype=x.dtype, device=x.device)
    for _ in range(num_steps):
        x = x + dt * velocity(x, t)
        t = t + dt
    return x
