"""Sigmoid focal loss (Lin et al. 2017) and the matching cost derived from it (Deformable DETR)."""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor


def sigmoid_focal_loss(logits: Tensor, targets: Tensor, alpha: float = 0.25, gamma: float = 2.0) -> Tensor:
    """Element-wise loss; logits and {0, 1} targets of the same shape."""
    p = logits.sigmoid()
    ce = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")
    p_t = p * targets + (1 - p) * (1 - targets)
    alpha_t = alpha * targets + (1 - alpha) * (1 - targets)
    return alpha_t * (1 - p_t).pow(gamma) * ce


def focal_class_cost(logits: Tensor, labels: Tensor, alpha: float = 0.25, gamma: float = 2.0) -> Tensor:
    """logits (Q, C), labels (M,) -> (Q, M): the focal loss of calling query q class labels[m], minus not."""
    p = logits.sigmoid()[:, labels]
    positive = alpha * (1 - p).pow(gamma) * -(p + 1e-8).log()
    negative = (1 - alpha) * p.pow(gamma) * -(1 - p + 1e-8).log()
    return positive - negative
