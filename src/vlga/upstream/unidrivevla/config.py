"""Typed configuration of the sparse perception front end; defaults are the tiny CPU demo, UniDriveVLA's
released nuScenes values (``configs/UniDriveVLA/unidrivevla_stage2_2b.py``) in the comments."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

#: Sparse4D's box key points: the centre and the six face centres at 0.45 of the box extent.
BOX_FACE_POINTS = [[0.0, 0.0, 0.0], [0.45, 0.0, 0.0], [-0.45, 0.0, 0.0], [0.0, 0.45, 0.0], [0.0, -0.45, 0.0],
                   [0.0, 0.0, 0.45], [0.0, 0.0, -0.45]]
#: UniDriveVLA's nuScenes ego box (x, y, z, log w, log l, log h, sin, cos, vx, vy, vz): 4.08 × 1.73 × 1.56 m,
#: heading +y, centre 1.84 m below LIDAR_TOP plus half its height. Bench2Drive uses 4.89 × 1.84 × 1.49 m.
NUSCENES_EGO_ANCHOR = [0.0, 0.5, -1.84 + 1.56 / 2, math.log(4.08), math.log(1.73), math.log(1.56), 1.0, 0.0, 0.0,
                       0.0, 0.0]


@dataclass
class SparsePerceptionConfig:
    """embed_dims / num_groups: decoder width and attention / aggregation groups (256 / 8).
    vision_dim: U's vision tower width (1024 at 2B, 1152 at 8B); num_levels: its raw levels used, one per
    DeepStack index plus the last block (4). num_det / num_map: anchors (900 / 100); num_occ: occupancy queries
    (625, UniDriveVLA's 25 × 25; 0 for its Bench2Drive model). box_encoder_dims: widths of the position, size,
    yaw and velocity embeddings, concatenated to embed_dims ([128, 32, 32, 64]). num_layers / num_stage1_layers:
    decoder layers in all and before the MoT (6 / 3). *_points: fixed key points (box-relative) and the number of
    learned ones per anchor; map key points: map_points samples × len(map_heights) × map_learnable_points.
    status_dims: the ego-status read-out (6: CAN acceleration and rotation rate; 9 adds the velocity). motion_*: modes and 0.5 s steps
    of the agents' motion (6 / 12). dropout / weight_dropout: attention and FFN dropout (0.1), aggregation
    weight dropout (0.15), training only.
    """

    embed_dims: int = 32
    num_groups: int = 4
    vision_dim: int = 32
    num_levels: int = 2
    num_views: int = 6
    num_det: int = 16
    num_map: int = 8
    num_occ: int = 16
    num_classes: int = 10
    num_map_classes: int = 3
    map_points: int = 20
    box_encoder_dims: list[int] = field(default_factory=lambda: [16, 4, 4, 8])
    num_layers: int = 2
    num_stage1_layers: int = 1
    det_fixed_points: list[list[float]] = field(default_factory=lambda: [list(p) for p in BOX_FACE_POINTS])
    det_learnable_points: int = 6
    ego_fixed_points: list[list[float]] = field(default_factory=lambda: [list(p) for p in BOX_FACE_POINTS])
    ego_learnable_points: int = 6
    map_learnable_points: int = 3
    map_heights_m: list[float] = field(default_factory=lambda: [0.0, 0.5, -0.5, 1.0, -1.0])
    ground_height_m: float = -1.84023
    ego_anchor: list[float] = field(default_factory=lambda: list(NUSCENES_EGO_ANCHOR))
    status_dims: int = 6
    motion_modes: int = 6
    motion_steps: int = 12
    ffn_ratio: int = 4
    dropout: float = 0.1
    weight_dropout: float = 0.15

    def __post_init__(self) -> None:
        if self.embed_dims % self.num_groups:
            raise ValueError(f"front_end.embed_dims {self.embed_dims} is not a multiple of num_groups "
                             f"{self.num_groups}")
        if sum(self.box_encoder_dims) != self.embed_dims or len(self.box_encoder_dims) != 4:
            raise ValueError(f"front_end.box_encoder_dims {self.box_encoder_dims} must be 4 widths summing to "
                             f"embed_dims {self.embed_dims}")
        if not 1 <= self.num_stage1_layers < self.num_layers:
            raise ValueError(f"front_end.num_stage1_layers {self.num_stage1_layers} must leave at least one of "
                             f"the {self.num_layers} layers for after the MoT")
        if len(self.ego_anchor) != 11:
            raise ValueError("front_end.ego_anchor needs 11 values (x, y, z, log w, log l, log h, sin, cos, "
                             "vx, vy, vz)")
        if self.num_occ and math.isqrt(self.num_occ) ** 2 != self.num_occ:
            raise ValueError(f"front_end.num_occ {self.num_occ} is not a square grid (or 0)")

    @property
    def num_stage2_layers(self) -> int:
        return self.num_layers - self.num_stage1_layers
