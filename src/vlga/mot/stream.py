"""What an expert hands the MoT: its tokens and the per-token facts the mask and positions need."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from torch import Tensor


@dataclass
class Stream:
    """An expert's tokens entering the MoT.

    tokens (B, N, D); valid (B, N) bool, False on padding; position_ids (3, B, N) when the expert owns its
    positions (M-RoPE), else None and the assembler continues 1-D ids after the preceding streams; segment
    (B, N) block ids for block_causal; extras: expert-private state carried from embed to read/loss; shared:
    features this expert's embed offers the embeds of later experts (e.g. U's vision levels for P's front end).
    """

    tokens: Tensor
    valid: Tensor
    position_ids: Tensor | None = None
    segment: Tensor | None = None
    extras: dict[str, Any] = field(default_factory=dict)
    shared: dict[str, Any] = field(default_factory=dict)
