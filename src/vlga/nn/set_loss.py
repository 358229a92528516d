"""DETR-style set loss: Hungarian matching on focal + L1 cost, focal over all queries, L1 on matched ones."""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from vlga.nn.focal_loss import focal_class_cost, sigmoid_focal_loss
from vlga.nn.matching import hungarian_match

# (pred, gt) -> element-wise |pred − gt|; broadcast (Q, 1, K) × (1, M, K) for costs, (N, K) × (N, K) pairs
Residual = Callable[[Tensor, Tensor], Tensor]


def abs_residual(pred: Tensor, gt: Tensor) -> Tensor:
    return (pred - gt).abs()


def set_loss(
    logits: Tensor,
    preds: Tensor,
    gt_labels: Tensor,
    gt_targets: Tensor,
    gt_mask: Tensor,
    cls_weight: float,
    reg_weight: float,
    residual: Residual = abs_residual,
) -> Tensor:
    """logits (B, Q, C), preds (B, Q, K); gt_labels (B, M) long, gt_targets (B, M, K), gt_mask (B, M) bool.

    Returns (cls_weight · focal + reg_weight · L1) summed and divided by the number of real objects.
    """
    cls_targets = torch.zeros_like(logits)
    reg_terms = []
    for b in range(logits.shape[0]):
        labels, targets = gt_labels[b][gt_mask[b]], gt_targets[b][gt_mask[b]]
        if labels.numel() == 0:
            continue
        cost = cls_weight * focal_class_cost(logits[b].float(), labels) + reg_weight * residual(
            preds[b, :, None].float(), targets[None].float()
        ).sum(-1)
        q_idx, g_idx = hungarian_match(cost)
        q_idx, g_idx = q_idx.to(logits.device), g_idx.to(logits.device)
        cls_targets[b, q_idx, labels[g_idx]] = 1.0
        reg_terms.append(residual(preds[b, q_idx].float(), targets[g_idx].float()).sum())
    num_objects = gt_mask.sum().clamp(min=1)
    cls_loss = sigmoid_focal_loss(logits.float(), cls_targets).sum()
    reg_loss = torch.stack(reg_terms).sum() if reg_terms else preds.sum() * 0.0
    return (cls_weight * cls_loss + reg_weight * reg_loss) / num_objects
