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
#: Bounds of :func:`visible`'s last visible order / segment: above / below every order and segment id.
_ALWAYS, _NEVER = torch.iinfo(torch.long).max, torch.iinfo(torch.long).min
#: Experts one set of rules can hold: :attr:`VisibilityRules.sees_bits` gives each a bit of an int64.
MAX_EXPERTS = 63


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

    def equals(self, other: "TokenMeta") -> bool:
        """Every field equal in shape and value (reads them on the host)."""
        return all(torch.equal(getattr(self, f), getattr(other, f)) for f in ("expert", "order", "segment", "valid"))


@dataclass(frozen=True)
class VisibilityRules:
    """sees_bits[q]: bit k set where expert q's queries may read expert k's keys (q != k), one integer per
    query expert, which :func:`visible` tests with one bitwise and instead of indexing a (query, key) table;
    pattern[e]: code of e's own pattern."""

    sees_bits: Tensor  # (E,) long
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
        if len(names) > MAX_EXPERTS:
            raise ValueError(f"experts: at most {MAX_EXPERTS} experts ({len(names)} configured)")
        codes = torch.tensor([PATTERN_CODES[patterns[n]] for n in names], dtype=torch.long)
        bits = (table.long() << torch.arange(len(names))).sum(dim=1)
        return VisibilityRules(bits, codes)

    def to(self, device: torch.device) -> "VisibilityRules":
        return VisibilityRules(self.sees_bits.to(device), self.pattern.to(device))


def visible(rules: VisibilityRules, q_expert: Tensor, q_order: Tensor, q_segment: Tensor,
            k_expert: Tensor, k_order: Tensor, k_segment: Tensor, k_valid: Tensor) -> Tensor:
    """Broadcasting rule: True where the query may attend to the key.

    Inside its own stream a query sees keys up to its last visible order (causal: its own order;
    bidirectional: every order) or segment (block_causal: its own segment). The per-query parts are folded
    into those two bounds before meeting the keys, so the dense (Nq × Nk) mask costs two comparisons there,
    not six; across streams the query's row of ``sees`` is one integer tested at the key's bit."""
    code = rules.pattern[q_expert]
    last_order = torch.where(code == 1, q_order, torch.where(code == 0, _ALWAYS, _NEVER))
    last_segment = torch.where(code == 2, q_segment, _NEVER)
    internal = (k_order <= last_order) | (k_segment <= last_segment)
    same = q_expert == k_expert
    cross = (rules.sees_bits[q_expert] & (1 << k_expert)) != 0
    # Bitwise rather than torch.where, which is slower on a dense boolean mask; the same values.
    return ((same & internal) | (~same & cross)) & k_valid


def dense_mask(rules: VisibilityRules, q: TokenMeta, k: TokenMeta, self_offset: int) -> Tensor:
    """Boolean mask (B, 1, Nq, Nk) for SDPA.

    Each query may always see its own key (at key index ``self_offset + i``), so a padded query row is never
    empty: SDPA would return NaN there. Padded queries' outputs are never read by valid tokens.
    """
    allowed = visible(rules, q.expert[:, :, None], q.order[:, :, None], q.segment[:, :, None],
                      k.expert[:, None, :], k.order[:, None, :], k.segment[:, None, :], k.valid[:, None, :])
    allowed.diagonal(offset=self_offset, dim1=1, dim2=2).fill_(True)
    return allowed.unsqueeze(1)


def flex_block_mask(rules: VisibilityRules, q: TokenMeta, k: TokenMeta, self_offset: int):
    """FlexAttention BlockMask evaluating :func:`visible` on the same metadata as :func:`dense_mask`."""
    from torch.nn.attention.flex_attention import create_block_mask

    def mask_mod(b, h, q_idx, kv_idx):
        ok = visible(rules, q.expert[b, q_idx], q.order[b, q_idx], q.segment[b, q_idx],
                     k.expert[b, kv_idx], k.order[b, kv_idx], k.segment[b, kv_idx], k.valid[b, kv_idx])
        return ok | (q_idx + self_offset == kv_idx)

    return create_block_mask(mask_mod, q.expert.shape[0], None, q.length, k.length,
                             device=q.expert.device)
