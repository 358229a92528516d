"""Optimal one-to-one assignment of predictions to ground truth (Hungarian algorithm)."""

from __future__ import annotations

import torch
from scipy.optimize import linear_sum_assignment
from torch import Tensor


def hungarian_match(cost: Tensor) -> tuple[Tensor, Tensor]:
    """cost (Q, M) -> (query_idx (K,), gt_idx (K,)) long, K = min(Q, M), minimising the summed cost.

    With more objects than queries the costliest objects stay unmatched (they still count in the loss's
    normaliser), so a tiny query budget degrades instead of failing.
    """
    rows, cols = linear_sum_assignment(cost.detach().float().cpu().numpy())
    return torch.as_tensor(rows, dtype=torch.long), torch.as_tensor(cols, dtype=torch.long)
