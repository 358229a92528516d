"""Visibility rules of the MoT, evaluated from per-token metadata.

One function, :func:`visible`, decides whether a query token may see a key token. The dense SDPA mask and
the FlexAttention block mask are both built from it, so training, inference and both backends share one
mask by construction (UniDriveVLA's train/test mask mismatch cannot recur).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from torch import Tensor

Pattern = Literal["bidirectional", "causal", "block_causal"]
PATTERN_CODES: dict[str, int] = {"bidirectional": 0, "causal": 1, "block_causal": 2}


@dataclass(frozen=True)
class TokenMeta:
    """Per-token facts the mask needs; every field is (B, N).

    expert: index of the owning expert in the MoT's expert order; order: index of the token inside its own
    stream (drives causal); segment: block id (drives block_causal); valid: False for padding.
    """

    expert: Tensor
    order: Tensor
    segment: Tensor
    valid: Tensor

    @staticmethod
    def cat(metas: list["TokenMeta"]) -> "TokenMeta":
        return TokenMeta(*(torch.cat([getattr(m, f) for m in metas], dim=1)
                           for f in ("expert", "order", "segment", "valid")))

    @property
    def length(self) -> int:
        return self.expert.shape[1]


@dataclass(frozen=True)
class VisibilityRules:
    """sees[q, k]: expert q's queries may read expert k's keys (q != k); pattern[e]: code of e's own pattern."""

    sees: Tensor  # (E, E) bool
    pattern: Tensor  # (E,) long

    @staticmethod
    def build(names: list[str], sees: dict[str, tuple[str, ...]], patterns: dict[str, str]) -> "VisibilityRules":
        index = {n: i for i, n in enumerate(names)}
        table = torch.zeros(len(names), len(names), dtype=torch.bool)
        for q, targets in sees.items():
            for k in targets:
                if k not in index:
                    raise ValueError(f"experts.{q}.config.sees: '{q}' sees '{k}', which is not configured "
                                     f"(configured: {', '.join(names)})")
                if k == q:
                    raise ValueError(f"experts.{q}.config.sees: '{q}' lists itself; its own visibility is set "
                                     "by 'pattern'")
                table[index[q], index[k]] = True
        codes = torch.tensor([PATTERN_CODES[patterns[n]] for n in names], dtype=torch.long)
        return VisibilityRules(table, codes)

    def to(self, device: torch.device) -> "VisibilityRules":
        return VisibilityRules(self.sees.to(device), self.pattern.to(device))


def visible(rules: VisibilityRules, q_expert: Tensor, q_order: Tensor, q_segment: Tensor,
            k_expert: Tensor, k_order: Tensor, k_segment: Tensor, k_valid: Tensor) -> Tensor:
    """Broadcasting rule: True where the query may attend to the key."""
    same = q_expert == k_expert
    code = rules.pattern[q_expert]
    internal = (code == 0) | ((code == 1) & (k_order <= q_order)) | ((code == 2) & (k_segment <= q_segment))
    cross = rules.sees[q_expert, k_expert]
    return torch.where(same, internal, cross) & k_valid


def dense_mask(rules: VisibilityRules, q: TokenMeta, k: TokenMeta, self_offset: int) -> Tensor:
    """Boolean mask (B, 1, Nq, Nk) for SDPA.

    Each query may always see its own key (at key index ``self_offset + i``), so a padded query row is never
    empty: SDPA would return NaN there. Padded queries' outputs are never read by valid tokens.
    """
    allowed = visible(rules, q.expert[:, :, None], q.order[:, :, None], q.segment[:, :, None],
                      k.expert[:, None, :], k.order[:, None, :], k.segment[:, None, :], k.valid[:, None, :])
    qi = torch.arange(q.length, device=allowed.device)[:, None] + self_offset
    ki = torch.arange(k.length, device=allowed.device)[None, :]
    return (allowed | (qi == ki)).unsqueeze(1)


def flex_block_mask(rules: VisibilityRules, q: TokenMeta, k: TokenMeta, self_offset: int):
    """FlexAttention BlockMask evaluating :func:`visible` on the same metadata as :func:`dense_mask`."""
    from torch.nn.attention.flex_attention import create_block_mask

    def mask_mod(b, h, q_idx, kv_idx):
        ok = visible(rules, q.expert[b, q_idx], q.order[b, q_idx], q.segment[b, q_idx],
                     k.expert[b, kv_idx], k.order[b, kv_idx], k.segment[b, kv_idx], k.valid[b, kv_idx])
        return ok | (q_idx + self_offset == kv_idx)

    return create_block_mask(mask_mod, q.expert.shape[0], None, q.length, k.length,
                             device=q.expert.device)
