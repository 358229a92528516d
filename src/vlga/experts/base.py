"""The one interface every expert implements, built-in or third-party."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import torch
from torch import Tensor, nn

from vlga.mot.layers import ExpertLayer, RMSNorm


@dataclass
class ExpertConfig:
    """Fields every expert shares; an expert's own Config subclasses this. Maps 1:1 to its YAML block.

    sees: names of the other configured experts whose tokens this expert's queries may read.
    pattern: visibility inside the expert's own stream (bidirectional | causal | block_causal by segment).
    """

    hidden_size: int = 64
    intermediate_size: int = 128
    num_layers: int = 2
    num_heads: int = 4
    num_kv_heads: int = 2
    head_dim: int = 16
    qk_norm: bool = True
    attention_bias: bool = False
    rms_norm_eps: float = 1e-6
    sees: list[str] = field(default_factory=list)
    pattern: str = "bidirectional"
    gradient_checkpointing: bool = False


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
    shared: dict[str, Tensor] = field(default_factory=dict)


StepFn = Callable[[Mapping[str, Any]], Mapping[str, Tensor]]


class Expert(nn.Module, ABC):
    """One MoT expert: its own per-layer norms, Q/K/V/O (+ q/k norms) and FFN, its embedding of its inputs,
    its read-out, its mask rule and its position rule.

    Class attributes declare what the trainer and exporter need to know:
    position_rule: "own" (embed returns M-RoPE ids) or "continue" (1-D ids after the preceding streams).
    frozen_parts: submodules no stage may train (pretrained feature sources such as a vision tower).
    training_only_parts: submodules dropped at inference and from exported weights.
    loss_names: the losses :meth:`loss` may return, addressed in configs as ``<expert>.<loss>``.
    """

    Config: ClassVar[type[ExpertConfig]] = ExpertConfig
    position_rule: ClassVar[str] = "continue"
    frozen_parts: ClassVar[tuple[str, ...]] = ()
    training_only_parts: ClassVar[tuple[str, ...]] = ()
    loss_names: ClassVar[tuple[str, ...]] = ()

    def __init__(self, config: ExpertConfig):
        super().__init__()
        if config.pattern not in ("bidirectional", "causal", "block_causal"):
            raise ValueError(f"{type(self).__name__}: pattern '{config.pattern}' is not one of "
                             "bidirectional, causal, block_causal")
        self.config = config
        self.layers = nn.ModuleList(
            ExpertLayer(config.hidden_size, config.intermediate_size, config.num_heads, config.num_kv_heads,
                        config.head_dim, config.qk_norm, config.attention_bias, config.rms_norm_eps)
            for _ in range(config.num_layers))
        self.norm = RMSNorm(config.hidden_size, config.rms_norm_eps)

    # --- inputs and outputs -------------------------------------------------------------------------
    @abstractmethod
    def embed(self, batch: Mapping[str, Any], upstream: Mapping[str, Mapping[str, Tensor]]) -> Stream:
        """Turn this expert's inputs in ``batch`` into tokens. ``upstream[name]``, for each expert embedded
        before this one, holds the features its embed shared (:attr:`Stream.shared`) and, once it has run in an
        earlier phase, its read-out (e.g. the perception expert's ego-status prediction)."""

    @abstractmethod
    def read(self, hidden: Tensor, stream: Stream, batch: Mapping[str, Any]) -> dict[str, Tensor]:
        """hidden (B, N, D) after the final norm -> named outputs."""

    def loss(self, outputs: Mapping[str, Tensor], stream: Stream, batch: Mapping[str, Any]) -> dict[str, Tensor]:
        """Scalar losses keyed by names from :attr:`loss_names`."""
        return {}

    def post_layer(self, index: int, hidden: Tensor, stream: Stream) -> Tensor:
        """Hook after MoT layer ``index`` (e.g. DeepStack injection); identity by default."""
        return hidden

    def generate(self, step: StepFn, batch: Mapping[str, Any], upstream: Mapping[str, Mapping[str, Tensor]],
                 ) -> dict[str, Tensor] | None:
        """Iterative inference (e.g. flow-matching sampling). ``step(overrides)`` re-embeds this expert with
        ``batch | overrides`` and runs it alone over the cached prefix, returning :meth:`read`'s outputs.
        Experts that decode in one pass return None."""
        return None

    def external_parts(self) -> tuple[str, ...]:
        """Submodules ("" = the whole expert) whose weights this config loads from files of their own (a
        pretrained checkpoint). While frozen they are left out of training checkpoints and reloaded from
        those files, so a 2B/8B run does not write its frozen backbones into every ``.ckpt``."""
        return ()

    def example_batch(self, batch_size: int, generator: torch.Generator) -> dict[str, Any]:
        """Minimal valid inputs for :meth:`embed`; used by the contract tests and by plugin authors."""
        raise NotImplementedError(f"{type(self).__name__} provides no example_batch")

    def example_upstream(self, batch_size: int, generator: torch.Generator) -> dict[str, dict[str, Tensor]]:
        """The ``upstream`` that :meth:`example_batch` needs, for experts that embed earlier experts' features."""
        return {}

    # --- facts derived from the config --------------------------------------------------------------
    @property
    def sees(self) -> tuple[str, ...]:
        return tuple(self.config.sees)

    @property
    def pattern(self) -> str:
        return self.config.pattern

    def is_frozen(self) -> bool:
        return not any(p.requires_grad for p in self.parameters())
