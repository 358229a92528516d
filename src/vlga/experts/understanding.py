"""The understanding expert U: Qwen3-VL's text decoder as this expert's MoT layers, fed by its vision tower.

The decoder layers are :class:`Expert`'s own ``layers`` (checkpoint ``model.language_model.layers.N.*``),
so U runs inside the MoT like any other expert; image tokens, DeepStack injection and M-RoPE ids are its own.
"""

from __future__ import annotations

from collections.abc import Mapping
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import torch
import torch.nn.functional as F
from einops import rearrange
from tokenizers import Tokenizer
from torch import Tensor, nn

from vlga.upstream.qwen3_vl.checkpoint import check_token_ids, expert_fields, load_weights
from vlga.upstream.qwen3_vl.config import Qwen3VLVisionConfig
from vlga.upstream.qwen3_vl.patchify import patchify
from vlga.upstream.qwen3_vl.presets import QWEN3_VL_PRESETS
from vlga.upstream.qwen3_vl.vision import Qwen3VLVisionTower
from vlga.config import from_dict
from vlga.conventions.rig import CAMERAS
from vlga.experts.base import Expert, ExpertConfig, Stream
from vlga.mot.protocol import RotarySpec
from vlga.text.processor import PROMPT_KEYS, PromptProcessor
from vlga.text.prompt import VIEW_ORDER, VIEW_TOKENS
from vlga.text.tokenizer import demo_tokenizer, load_tokenizer


@dataclass
class UnderstandingConfig(ExpertConfig):
    """Qwen3-VL text decoder + vision tower; defaults are the tiny CPU demo (preset ``qwen3_vl_tiny``; the
    published sizes are ``qwen3_vl_2b`` / ``qwen3_vl_8b``).

    rope_theta / mrope_section: the decoder's M-RoPE; the MoT applies it to every stream. checkpoint: a
    Hugging Face Qwen3-VL directory, loaded at construction (the architecture fields must match it; see
    :func:`load_qwen3_vl`). tokenizer: a tokenizer.json; default the checkpoint's, else the generated demo.
    view_tokens: tags in prompt order; view_order: batch view shown at each prompt slot. history_layout: the
    past the prompt shows (vlga.conventions.history): ``unidrivevla``, UniDriveVLA's -1.5 ... 0 s, which its
    checkpoints were trained on; ``batch``, ``ego_past_traj`` as it is (the tiny demo's).
    """

    pattern: str = "causal"
    vocab_size: int = 1024
    tie_word_embeddings: bool = True
    rope_theta: float = 5_000_000.0
    mrope_section: list[int] = field(default_factory=lambda: [4, 2, 2])
    vision: Qwen3VLVisionConfig = field(default_factory=Qwen3VLVisionConfig)
    checkpoint: str | None = None
    tokenizer: str | None = None
    num_views: int = len(CAMERAS)
    view_tokens: list[str] = field(default_factory=lambda: list(VIEW_TOKENS))
    view_order: list[int] = field(default_factory=lambda: list(VIEW_ORDER))
    history_layout: str = "unidrivevla"
    compute_logits: bool = False


class UnderstandingExpert(Expert):
    Config: ClassVar[type[ExpertConfig]] = UnderstandingConfig
    position_rule: ClassVar[str] = "own"
    frozen_parts: ClassVar[tuple[str, ...]] = ("visual",)
    static_parts: ClassVar[tuple[str, ...]] = ("visual",)  # the prompt around its tokens varies by tick
    presets = QWEN3_VL_PRESETS

    def __init__(self, config: UnderstandingConfig):
        views = list(range(config.num_views))
        if len(config.view_tokens) != config.num_views or sorted(config.view_order) != views:
            raise ValueError(f"understanding: view_tokens ({len(config.view_tokens)}) and view_order "
                             f"{config.view_order} must cover num_views = {config.num_views} views once each")
        if config.vision.out_hidden_size != config.hidden_size:
            raise ValueError(f"understanding: vision.out_hidden_size {config.vision.out_hidden_size} differs "
                             f"from hidden_size {config.hidden_size}")
        if len(config.vision.deepstack_visual_indexes) > config.num_layers:
            raise ValueError("understanding: more DeepStack features than decoder layers")
        # With a checkpoint every parameter is built on the meta device and then takes the stored tensor, so
        # an 8B model never exists twice in memory.
        with torch.device("meta") if config.checkpoint else nullcontext():
            super().__init__(config)
            self.embed_tokens = nn.Embedding(config.vocab_size, config.hidden_size)
            self.lm_head = (None if config.tie_word_embeddings
                            else nn.Linear(config.hidden_size, config.vocab_size, bias=False))
            self.visual = Qwen3VLVisionTower(config.vision)
        self.tokenizer = self._tokenizer(config)
        self.processor = PromptProcessor(self.tokenizer, config.view_tokens, config.vision.factor,
                                         config.history_layout)
        top = max(self.tokenizer.get_vocab_size(with_added_tokens=True),
                  max(self.processor.prompt.view_ids) + 1)
        if top > config.vocab_size:
            raise ValueError(f"understanding: the tokenizer has ids up to {top - 1}, beyond vocab_size "
                             f"{config.vocab_size}")
        if config.checkpoint:
            check_token_ids(config.checkpoint, self.tokenizer)
            # Some exports of tied models still store the (identical) head; the embedding is the one used.
            tied_head = ("lm_head.weight",) if config.tie_word_embeddings else ()
            load_weights(self, config.checkpoint, ignore=tied_head)

    def external_weights(self) -> dict[str, str]:
        return {"": self.config.checkpoint} if self.config.checkpoint else {}

    @property
    def rope(self) -> RotarySpec:
        """The decoder's M-RoPE: the MoT applies it to every stream."""
        return RotarySpec(float(self.config.rope_theta), tuple(self.config.mrope_section))

    @staticmethod
    def _tokenizer(config: UnderstandingConfig) -> Tokenizer:
        # The demo tokenizer only goes with the demo model: a checkpoint's token ids are its tokenizer's.
        if config.tokenizer:
            tok = load_tokenizer(config.tokenizer)
        elif config.checkpoint:
            tok = load_tokenizer(Path(config.checkpoint) / "tokenizer.json", "understanding.checkpoint")
        else:
            tok = demo_tokenizer()
        # UniDriveVLA appends its view tags to Qwen's vocabulary as ordinary added tokens.
        tok.add_tokens([t for t in config.view_tokens if tok.token_to_id(t) is None])
        return tok

    # --- inputs and outputs -------------------------------------------------------------------------
    def embed(self, batch: Mapping[str, Any], upstream: Mapping[str, Mapping[str, Tensor]]) -> Stream:
        """images (B, V, 3, H, W) in [0, 1] and the processor's input_ids / attention_mask / visual_mask
        (B, N), position_ids (B, 3, N) -> Stream of N tokens.

        extras: input_ids (B, N), visual_mask (B, N), deepstack [(B, N, D)] (zero off the image tokens).
        shared: vision_levels (B, V, levels, gh*gw, C) (the tower's raw levels, batch view order, merge-block
        token order) and vision_grid = (gh, gw, merge) patches, as ints.
        """
        images = batch["images"]
        if images.ndim != 5 or images.shape[1] != self.config.num_views:
            raise ValueError(f"understanding: images must be (B, {self.config.num_views}, 3, H, W), got "
                             f"{tuple(images.shape)}")
        missing = [k for k in PROMPT_KEYS if k not in batch]
        if missing:
            raise KeyError(f"understanding: the batch has no '{missing[0]}'; build batches through the "
                           "policy's processor (VLGAPolicy.processor(), which the DataModule and agent run)")
        b = images.shape[0]
        ordered = images[:, list(self.config.view_order)]
        patches, grid = patchify(ordered, self.config.vision)
        vision, deepstack, raw = self.visual(patches, grid)
        ids, visual = batch["input_ids"], batch["visual_mask"]
        positions = rearrange(batch["position_ids"], "b three n -> three b n")

        tokens = self.embed_tokens(ids)
        mask = visual.unsqueeze(-1)
        tokens = tokens.masked_scatter(mask, self._per_sample(vision, b).to(tokens.dtype))
        stacked = [torch.zeros_like(tokens).masked_scatter(mask, self._per_sample(f, b).to(tokens.dtype))
                   for f in deepstack]
        # Shared in batch view order: later experts (P's sparse front end) need not know the prompt's order.
        batch_order = [list(self.config.view_order).index(v) for v in range(self.config.num_views)]
        levels = rearrange(torch.stack(raw, dim=1), "(b v) l n c -> b v l n c", b=b)[:, batch_order]
        # The grid is a shape, so it travels as ints: reading it back from a tensor would sync with the host.
        shared = {"vision_levels": levels, "vision_grid": (*grid, self.config.vision.spatial_merge_size)}
        return Stream(tokens, batch["attention_mask"], positions,
                      extras={"input_ids": ids, "visual_mask": visual, "deepstack": stacked}, shared=shared)

    @staticmethod
    def _per_sample(features: Tensor, batch: int) -> Tensor:
        """(B*V, n, D) in prompt view order -> (B, V*n, D)."""
        return rearrange(features, "(b v) n d -> b (v n) d", b=batch)

    def post_layer(self, index: int, hidden: Tensor, stream: Stream) -> Tensor:
        """DeepStack: decoder layer i's output gains vision feature i at the image tokens."""
        deepstack = stream.extras["deepstack"]
        return hidden + deepstack[index] if index < len(deepstack) else hidden

    def read(self, hidden: Tensor, stream: Stream, batch: Mapping[str, Any]) -> dict[str, Tensor]:
        """hidden (B, N, D) -> {"hidden"} and, with compute_logits, {"logits" (B, N, vocab)}."""
        out = {"hidden": hidden}
        if self.config.compute_logits:
            weight = self.embed_tokens.weight if self.lm_head is None else self.lm_head.weight
            out["logits"] = F.linear(hidden, weight)
        return out

    def example_batch(self, batch_size: int, generator: torch.Generator) -> dict[str, Any]:
        factor = self.config.vision.factor
        shape = (batch_size, self.config.num_views, self.config.vision.in_channels, 2 * factor, 3 * factor)
        return self.processor({
            "images": torch.rand(shape, generator=generator),
            "command": torch.randint(0, 3, (batch_size,), generator=generator),
            "ego_past_traj": torch.randn(batch_size, 4, 2, generator=generator) * 5.0,
        })


def load_qwen3_vl(checkpoint_dir: str | Path, **overrides: Any) -> UnderstandingExpert:
    """The U expert a Hugging Face Qwen3-VL directory describes, loaded strictly; ``overrides`` set other
    config fields (e.g. compute_logits=True, tokenizer=...; vision={...} merges into the vision block).
    Parameters keep the stored dtype (bfloat16 for the published weights) and live on the CPU."""
    fields = expert_fields(checkpoint_dir)
    vision = {**fields.pop("vision"), **overrides.pop("vision", {})}
    data = {**fields, **overrides, "vision": vision, "checkpoint": str(checkpoint_dir)}
    return UnderstandingExpert(from_dict(UnderstandingConfig, data, "qwen3_vl"))
