"""Typed sizes of the DVGT-2 geometry backbone (DINOv3 patch encoder + alternating-attention aggregator)."""

from __future__ import annotations

from dataclasses import dataclass, field

from vlga.config import from_dict


@dataclass
class DINOv3Config:
    """The DINOv3 ViT patch encoder; its width is the aggregator's ``embed_dim`` (tokens flow straight in)."""

    depth: int = 24
    num_heads: int = 16
    mlp_ratio: float = 4.0
    num_storage_tokens: int = 4
    rope_base: float = 100.0
    norm_eps: float = 1e-5


@dataclass
class DVGT2Config:
    """Aggregator sizes; defaults are the published DVGT-2 (preset "full")."""

    embed_dim: int = 1024
    depth: int = 24
    num_heads: int = 16
    mlp_ratio: float = 4.0
    patch_size: int = 16
    num_register_tokens: int = 4
    # DVGT-2 names these future_frame_window (8) + relative_pose_window (1).
    num_ego_tokens: int = 9
    # Aggregator layers whose [cross-frame, cross-view, intra-view] outputs are concatenated, in this order.
    feature_layers: list[int] = field(default_factory=lambda: [-1])
    rope_sections: tuple[int, int, int] = (12, 10, 10)
    rope_base: float = 1000.0
    # Cross-frame attention is block-causal in time (DVGT-2 trains with use_causal_mask=True).
    causal_time: bool = True
    layerscale_init: float = 0.01
    encoder_layerscale_init: float = 1e-5
    encoder: DINOv3Config = field(default_factory=DINOv3Config)
    image_mean: tuple[float, float, float] = (0.485, 0.456, 0.406)
    image_std: tuple[float, float, float] = (0.229, 0.224, 0.225)

    def __post_init__(self) -> None:
        dim = self.embed_dim
        for name, heads in (("aggregator", self.num_heads), ("encoder", self.encoder.num_heads)):
            if dim % heads:
                raise ValueError(f"DVGT2Config: {heads} {name} heads do not divide embed_dim {dim}")
        sections, half = tuple(self.rope_sections), self.head_dim // 2
        if sum(sections) != half:
            raise ValueError(f"DVGT2Config: rope_sections {sections} must sum to head_dim/2 = {half}")
        encoder_head_dim = self.embed_dim // self.encoder.num_heads
        if encoder_head_dim % 4:
            raise ValueError(f"DVGT2Config: encoder head dim {encoder_head_dim} must be a multiple of 4")
        if not self.feature_layers:
            raise ValueError("DVGT2Config: feature_layers must name at least one layer")
        bad = [i for i in self.feature_layers if not -self.depth <= i < self.depth]
        if bad:
            raise ValueError(f"DVGT2Config: feature layer {bad[0]} out of range for depth {self.depth}")

    @property
    def head_dim(self) -> int:
        return self.embed_dim // self.num_heads

    @property
    def num_special_tokens(self) -> int:
        """Ego-pose + register tokens that precede the patches of every image."""
        return self.num_ego_tokens + self.num_register_tokens

    @property
    def feature_layer_indices(self) -> list[int]:
        """``feature_layers`` as non-negative indices."""
        return [i % self.depth for i in self.feature_layers]

    @classmethod
    def preset(cls, name: str) -> DVGT2Config:
        """A named size from :data:`DVGT2_PRESETS`."""
        if name not in DVGT2_PRESETS:
            raise ValueError(f"DVGT2Config.preset: unknown preset '{name}' (valid: {', '.join(DVGT2_PRESETS)})")
        return from_dict(cls, DVGT2_PRESETS[name], f"dvgt2 preset '{name}'")


#: Named DVGT2Config blocks (``backbone: {type: dvgt2, config: {preset: ...}}``): "full" is the published
#: DVGT-2 (ViT-L/16 encoder, 24 x 3 aggregator blocks; the config defaults), "tiny" the CPU test size.
DVGT2_PRESETS: dict[str, dict] = {
    "full": {},
    "tiny": {"embed_dim": 32, "depth": 2, "num_heads": 2, "rope_sections": [4, 2, 2],
             "encoder": {"depth": 2, "num_heads": 2}},
}
