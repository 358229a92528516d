"""What the MoT needs from an expert, stated here so the assembler depends on no expert implementation.

``vlga.experts.Expert`` satisfies it; anything else with these members runs in the MoT as well. Per layer
the MoT calls ``layers[i].qkv`` and ``layers[i].finish`` (never a layer's ``forward``), so each expert's
layer stays one module that can be wrapped (checkpointed, sharded) on its own.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

from torch import Tensor

from vlga.mot.stream import Stream


@dataclass(frozen=True)
class RotarySpec:
    """The rotary embedding an expert's pretrained weights expect: base ``theta`` and the M-RoPE frequency
    pairs per (t, h, w) axis (``sections``, summing to head_dim / 2)."""

    theta: float
    sections: tuple[int, int, int]


class LayerProtocol(Protocol):
    def qkv(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """x (B, N, D) -> q (B, H, N, Dh), k / v (B, Hkv, N, Dh), before RoPE."""

    def finish(self, x: Tensor, attn: Tensor) -> Tensor:
        """x (B, N, D) residual stream, attn (B, H, N, Dh) -> x (B, N, D) after O-projection and FFN."""


class AttentionShape(Protocol):
    """The config fields the MoT reads: every expert of one MoT must agree on the first four."""

    num_layers: int
    num_heads: int
    num_kv_heads: int
    head_dim: int
    gradient_checkpointing: bool


class ExpertProtocol(Protocol):
    """One stream of the MoT: its layers, final norm, mask rule (``sees``, ``pattern``) and position rule
    (``"own"``: its Stream carries M-RoPE ids; ``"continue"``: 1-D ids after the preceding streams).
    ``rope`` is the rotary embedding its weights were trained with (a pretrained VLM's), or None."""

    config: AttentionShape
    layers: Sequence[LayerProtocol]
    position_rule: str

    @property
    def sees(self) -> tuple[str, ...]: ...

    @property
    def pattern(self) -> str: ...

    @property
    def rope(self) -> RotarySpec | None: ...

    def norm(self, hidden: Tensor) -> Tensor: ...

    def post_layer(self, index: int, hidden: Tensor, stream: Stream) -> Tensor: ...
