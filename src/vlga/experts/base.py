"""The one interface every expert implements, built-in or third-party."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import torch
from torch import Tensor, nn

from vlga.mot.protocol import RotarySpec
from vlga.mot.stream import Stream
from vlga.nn.expert_layer import ExpertLayer
from vlga.nn.norm import RMSNorm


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


StepFn = Callable[[Mapping[str, Any]], Mapping[str, Tensor]]


class Expert(nn.Module, ABC):
    """One MoT expert: its own per-layer norms, Q/K/V/O (+ q/k norms) and FFN, its embedding of its inputs,
    its read-out, its mask rule and its position rule.

    Class attributes declare what the trainer and exporter need to know:
    position_rule: "own" (embed returns M-RoPE ids) or "continue" (1-D ids after the preceding streams).
    frozen_parts: submodules no stage may train (pretrained feature sources such as a vision tower).
    static_parts: submodules (their forward) or methods, dotted from the expert, whose inputs have the same
    shapes at every plan of one camera setup, whatever the prompt's length: what a compiled plan compiles in
    the prefix (``VLGAPolicy.compile_planning``).
    training_only_parts: submodules dropped at inference and from exported weights.
    loss_names: the losses :meth:`loss` may return, addressed in configs as ``<expert>.<loss>``.
    presets: named YAML blocks a config may start from (``preset: <name>``, then field overrides).

    A constructor rejects a bad config with ValueError; a ConfigError it raises names the key relative to
    the expert's YAML block (``config.backbone.config.depth: ...``), and the registry prefixes the block.
    """

    Config: ClassVar[type[ExpertConfig]] = ExpertConfig
    position_rule: ClassVar[str] = "continue"
    frozen_parts: ClassVar[tuple[str, ...]] = ()
    static_parts: ClassVar[tuple[str, ...]] = ()
    training_only_parts: ClassVar[tuple[str, ...]] = ()
    loss_names: ClassVar[tuple[str, ...]] = ()
    presets: ClassVar[Mapping[str, Mapping[str, Any]]] = {}
    #: A data-side step ``embed`` relies on (batch dict -> batch dict, picklable), e.g. tokenizing the prompt:
    #: work that reads tensor values, so it runs where batches are built, never inside the forward.
    processor: Callable[[dict], dict] | None = None
    #: An oracle's flag: inference reads the batch's GT ``pointmap`` / ``pointmap_valid``, which a car never has
    #: (in closed loop only the embedded simulator's privileged one, `vlga.sim.gt_pointmap`).
    reads_gt_pointmap: ClassVar[bool] = False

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

    def condition(self, batch: Mapping[str, Any], upstream: Mapping[str, Mapping[str, Tensor]],
                  ) -> dict[str, Tensor] | None:
        """The per-plan part of an inference :meth:`embed`: what no sampling step changes (e.g. status and
        history tokens), computed once per plan, for :meth:`embed_step`. None (the default): every step
        re-embeds with :meth:`embed`."""
        return None

    def upstream_reads(self) -> tuple[str, ...]:
        """The experts whose read-outs (not only the features their embed shares) this expert's inference
        :meth:`condition` / :meth:`embed` / :meth:`generate` read from ``upstream``; a plan that returns only
        the planner's outputs runs no other expert's read-out. Default: every expert it sees."""
        return self.sees

    def embed_step(self, conditioning: Mapping[str, Tensor], batch: Mapping[str, Any]) -> Stream:
        """The per-step rest of :meth:`embed`: equals ``embed(batch, upstream)`` for the ``upstream``
        ``conditioning`` came from, ``batch`` carrying the step's overrides. Every step's Stream has the same
        metadata (valid, segment, position ids, length), so the MoT builds its mask and positions once per plan;
        the step reads tensors only (no host sync), so it compiles as one graph."""
        raise NotImplementedError(f"{type(self).__name__} returns a conditioning but implements no embed_step")

    def generate(self, step: StepFn, batch: Mapping[str, Any], upstream: Mapping[str, Mapping[str, Tensor]],
                 ) -> dict[str, Tensor] | None:
        """Iterative inference (e.g. flow-matching sampling). ``step(overrides)`` re-embeds this expert with
        ``batch | overrides`` (:meth:`embed_step` where :meth:`condition` splits the embed) and runs it alone
        over the cached prefix, returning :meth:`read`'s outputs.
        Experts that decode in one pass return None."""
        return None

    def external_weights(self) -> dict[str, str]:
        """{submodule ("" = the whole expert): file} for the parts this config loads from files of their own
        (pretrained checkpoints). While frozen they are left out of training checkpoints and reloaded from
        those files, so a 2B/8B run does not write its frozen backbones into every ``.ckpt``."""
        return {}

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

    @property
    def rope(self) -> RotarySpec | None:
        """The rotary embedding this expert's pretrained weights expect; None lets the MoT choose."""
        return None

    @property
    def readout_parts(self) -> tuple[str, ...]:
        """Submodules only this expert's own read-out reaches: past the last layer's joint attention (its output
        projection, norm and MLP), the final norm, and the training-only parts (nothing else may read what
        inference drops). Later experts read this expert's keys and values, so an expert trained only through
        them (no active loss of its own) gets no gradient here: a stage's ``frozen_readouts``."""
        last = f"layers.{self.config.num_layers - 1}"
        return (f"{last}.self_attn.o_proj", f"{last}.post_attention_layernorm", f"{last}.mlp", "norm",
                *self.training_only_parts)

    def is_frozen(self) -> bool:
        return not any(p.requires_grad for p in self.parameters())
