"""Typed configuration of the Qwen3-VL vision tower (names follow the checkpoint's ``vision_config``)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Qwen3VLVisionConfig:
    """Vision tower of Qwen3-VL; defaults are the tiny CPU demo. image_mean/std come from the checkpoint's
    preprocessor_config.json. deepstack_visual_indexes: blocks whose outputs feed the first text layers."""

    depth: int = 2
    hidden_size: int = 32
    intermediate_size: int = 64
    num_heads: int = 2
    in_channels: int = 3
    patch_size: int = 16
    temporal_patch_size: int = 2
    spatial_merge_size: int = 2
    out_hidden_size: int = 64
    num_position_embeddings: int = 64
    deepstack_visual_indexes: list[int] = field(default_factory=lambda: [0])
    hidden_act: str = "gelu_pytorch_tanh"
    rope_theta: float = 10_000.0
    layer_norm_eps: float = 1e-6
    image_mean: list[float] = field(default_factory=lambda: [0.5, 0.5, 0.5])
    image_std: list[float] = field(default_factory=lambda: [0.5, 0.5, 0.5])

    def __post_init__(self) -> None:
        if self.hidden_size % self.num_heads:
            raise ValueError(f"vision.hidden_size {self.hidden_size} is not a multiple of num_heads "
                             f"{self.num_heads}")
        if (self.hidden_size // self.num_heads) % 4:
            raise ValueError("vision head_dim must be a multiple of 4 (2-D RoPE splits it between rows and "
                             "columns)")
        side = round(self.num_position_embeddings ** 0.5)
        if side * side != self.num_position_embeddings:
            raise ValueError(f"vision.num_position_embeddings {self.num_position_embeddings} is not a square")
        bad = [i for i in self.deepstack_visual_indexes if not 0 <= i < self.depth]
        if bad:
            raise ValueError(f"vision.deepstack_visual_indexes {bad} outside the {self.depth} vision blocks")
        if len(self.image_mean) != self.in_channels or len(self.image_std) != self.in_channels:
            raise ValueError(f"vision.image_mean/image_std need {self.in_channels} values each")

    @property
    def factor(self) -> int:
        """Image sides must be multiples of this: one merged token covers factor × factor pixels."""
        return self.patch_size * self.spatial_merge_size
