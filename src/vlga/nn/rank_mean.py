"""A value averaged over the data-parallel ranks, for losses whose normaliser must be global."""

from __future__ import annotations

import torch.distributed as dist
from torch import Tensor


def mean_over_ranks(value: Tensor) -> Tensor:
    """value (any shape) -> its mean over the ranks of the default process group, detached; ``value`` itself
    without one (or with one rank). A collective: every rank must call it at the same point."""
    if not (dist.is_available() and dist.is_initialized()) or dist.get_world_size() == 1:
        return value
    total = value.detach().float().clone()
    dist.all_reduce(total)
    return total / dist.get_world_size()
