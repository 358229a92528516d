"""The shadow weights of an exponential moving average, sharded or not (no training framework here)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import torch
from torch.distributed.tensor import DTensor, distribute_tensor


def full(t: torch.Tensor) -> torch.Tensor:
    """A sharded (DTensor) tensor gathered whole (a collective: every rank calls it); others as they are."""
    return t.full_tensor() if isinstance(t, DTensor) else t


def shadow_of(params: Iterable[tuple[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """A copy of each named trainable parameter, placed as it is (a shard under FSDP2)."""
    return {n: p.detach().clone() for n, p in params if p.requires_grad}


@torch.no_grad()
def update(shadow: Mapping[str, torch.Tensor], params: Mapping[str, torch.Tensor], momentum: float) -> None:
    """shadow <- shadow + momentum * (param - shadow), shard by shard."""
    for n, s in shadow.items():
        s.lerp_(params[n].detach(), momentum)


def gathered(shadow: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Whole CPU tensors, the same whichever strategy placed them (what checkpoints hold)."""
    return {n: full(t.detach()).cpu() for n, t in shadow.items()}


def placed(state: Mapping[str, torch.Tensor], params: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Whole tensors from a checkpoint placed as their parameters are: this rank's shard under FSDP2 (a sharded
    checkpoint's shards, already DTensors, as they are)."""
    out = {}
    for n, t in state.items():
        p = params[n]
        if isinstance(t, DTensor):
            out[n] = t
        elif isinstance(p, DTensor):
            out[n] = distribute_tensor(t.to(p.dtype), p.device_mesh, p.placements)
        else:
            out[n] = t.to(p.device).clone()
    return out
