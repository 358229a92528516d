"""The sparse perception front end: U's raw vision levels -> P's input tokens, and P's output -> read-outs.

Tokens, in UniDriveVLA's order (``QwenVL3APlanningHead.embed_perception``): det (N) | map (M) | occupancy
queries (O) | ego (1) | motion (N). det / map / ego are the stage-1 instance feature plus its anchor embedding,
each through the modality's up-projection (so its bias counts twice, as there); motion is each agent's best
mode query, up-projected; occupancy queries are learned. P's output, down-projected, replaces the instance
features of the stage-2 decoder layers, whose last layer gives boxes, polylines, the ego status and motion.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from einops import rearrange
from torch import Tensor, nn

from vlga.upstream.unidrivevla.anchors import default_box_anchors, default_map_anchors
from vlga.upstream.unidrivevla.config import SparsePerceptionConfig
from vlga.upstream.unidrivevla.decoder import Cameras, Instances, Stage1, Stage2, UnifiedDecoder
from vlga.upstream.unidrivevla.ego import EgoFeatureEncoder
from vlga.upstream.unidrivevla.fusion import FeatureFusion

#: Sparse4D's initial class bias: a prior probability of 0.01 per class.
CLASS_PRIOR_BIAS = -4.59511985013459


@dataclass(frozen=True)
class FrontEndState:
    """What the read-out needs from the embedding: the cameras and stage 1."""

    cams: Cameras
    stage1: Stage1


class SparseFrontEnd(nn.Module):
    def __init__(self, config: SparsePerceptionConfig, hidden_size: int):
        super().__init__()
        c, e = config, config.embed_dims
        self.config = c
        self.fusion = FeatureFusion(c.vision_dim, e, c.num_levels)
        self.det_anchor = nn.Parameter(default_box_anchors(c.num_det))
        self.det_feature = nn.Parameter(torch.zeros(c.num_det, e))
        self.map_anchor = nn.Parameter(default_map_anchors(c.num_map, c.map_points))
        self.map_feature = nn.Parameter(nn.init.xavier_uniform_(torch.empty(c.num_map, e)))
        self.register_buffer("ego_anchor", torch.tensor([c.ego_anchor], dtype=torch.float32))
        self.ego_encoder = EgoFeatureEncoder(e)
        self.decoder = UnifiedDecoder(c)
        self.det_up, self.map_up, self.ego_up, self.motion_up = (nn.Linear(e, hidden_size) for _ in range(4))
        self.det_down, self.map_down, self.ego_down, self.motion_down = (nn.Linear(hidden_size, e) for _ in range(4))
        # UniDriveVLA's Bench2Drive model has none (num_occ 0), and no tensor for them.
        self.occ_queries = nn.Parameter(torch.randn(c.num_occ, hidden_size)) if c.num_occ else None
        self.counts = (c.num_det, c.num_map, c.num_occ, 1, c.num_det)
        self._init_heads()

    def _init_heads(self) -> None:
        # Sparse4D's start: uniform aggregation weights, rare classes.
        for layer in self.decoder.layers:
            for agg in (layer.det_aggregation, layer.map_aggregation, layer.ego_aggregation):
                nn.init.zeros_(agg.weights_fc.weight)
                nn.init.zeros_(agg.weights_fc.bias)
            for head in (layer.det_refine.cls_layers, layer.map_refine.cls_layers):
                nn.init.constant_(head[-1].bias, CLASS_PRIOR_BIAS)

    def encode(self, levels: Tensor, grid: tuple[int, int], merge: int, projection: Tensor, image_wh: Tensor
               ) -> tuple[Tensor, FrontEndState]:
        """levels (B, V, levels, gh·gw, C) merge-block order; projection (B, V, 4, 4) LIDAR_TOP -> pixels;
        image_wh (B, V, 2) -> tokens (B, N + M + O + 1 + N, hidden), state."""
        b = levels.shape[0]
        cams = Cameras(self.fusion(levels, grid, merge), projection, image_wh)
        dec = self.decoder

        def start(feature: Tensor, anchor: Tensor, encoder: nn.Module) -> Instances:
            anchor = anchor.expand(b, *anchor.shape[-2:])
            return Instances(feature.expand(b, *feature.shape[-2:]), anchor, encoder(anchor))

        det = start(self.det_feature, self.det_anchor, dec.box_encoder)
        map_ = start(self.map_feature, self.map_anchor, dec.point_encoder)
        ego = start(self.ego_encoder(cams.maps[:, 0, -1]), self.ego_anchor, dec.box_encoder)  # front view, last level
        s1 = dec.stage1(det, map_, ego, cams)
        occ = [] if self.occ_queries is None else [self.occ_queries.expand(b, -1, -1)]
        tokens = torch.cat([
            self.det_up(s1.det.feature) + self.det_up(s1.det.embed),
            self.map_up(s1.map.feature) + self.map_up(s1.map.embed),
            *occ,
            self.ego_up(s1.ego.feature) + self.ego_up(s1.ego.embed),
            self.motion_up(s1.motion_token)], dim=1)
        return tokens, FrontEndState(cams, s1)

    def decode(self, hidden: Tensor, state: FrontEndState) -> tuple[Stage2, Tensor]:
        """hidden (B, N + M + O + 1 + N, hidden) after P -> stage 2 and the occupancy tokens (B, O, hidden)."""
        det, map_, occ, ego, motion = hidden.split(self.counts, dim=1)
        s2 = self.decoder.stage2(state.stage1, self.det_down(det), self.map_down(map_), self.ego_down(ego),
                                 self.motion_down(motion), state.cams)
        return s2, occ

    def polylines(self, anchor: Tensor) -> Tensor:
        """(…, 2·P) -> (…, P, 2) metres."""
        return rearrange(anchor, "... (p two) -> ... p two", two=2)
