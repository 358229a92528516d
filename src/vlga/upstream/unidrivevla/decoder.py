"""UniDriveVLA's unified perception decoder: det / map / ego instances refined layer by layer over the camera
features, split around the MoT (stage 1 builds P's tokens, stage 2 reads P's output back).

One layer: graph attention (det self-attention on [feature, anchor embedding] through fc_before / fc_after,
map self-attention, ego attending to det + map), norm, deformable aggregation per modality, FFN, norm, and the
refinement heads. This is the first-frame path of UniDriveVLA's decoder: no instances are cached from an
earlier frame, so its temporal attention has nothing to attend to and is not part of this module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import torch
from torch import Tensor, nn

from vlga.upstream.unidrivevla.aggregation import DeformableAggregation
from vlga.upstream.unidrivevla.anchors import (
    COS,
    SIN,
    BoxAnchorEncoder,
    PointAnchorEncoder,
    default_motion_anchors,
)
from vlga.upstream.unidrivevla.attention import InstanceAttention
from vlga.upstream.unidrivevla.config import SparsePerceptionConfig
from vlga.upstream.unidrivevla.ffn import AsymmetricFFN
from vlga.upstream.unidrivevla.keypoints import BoxKeyPoints, PointKeyPoints
from vlga.upstream.unidrivevla.refine import (
    BoxRefinement,
    EgoStatusRefinement,
    MotionRefinement,
    PointRefinement,
)

#: Time since the previous frame that a first frame's velocity refinement divides by (Sparse4D's default), s.
FIRST_FRAME_INTERVAL_S = 0.5


@dataclass(frozen=True)
class Instances:
    """One modality's running state: feature (B, N, E), anchor (B, N, A), anchor embedding (B, N, E)."""

    feature: Tensor
    anchor: Tensor
    embed: Tensor


@dataclass(frozen=True)
class Cameras:
    """maps (B, V, levels, E, h, w); projection (B, V, 4, 4) LIDAR_TOP -> pixels; image_wh (B, V, 2) pixels."""

    maps: Tensor
    projection: Tensor
    image_wh: Tensor


@dataclass(frozen=True)
class LayerPredictions:
    """One layer's refinement outputs: det anchor (B, N, 11), logits (B, N, C), quality (B, N, 2); map polyline
    (B, M, 2·P), logits (B, M, Cm); ego status (B, status_dims)."""

    det_anchor: Tensor
    det_logits: Tensor
    det_quality: Tensor
    map_anchor: Tensor
    map_logits: Tensor
    ego_status: Tensor


def position_sine_embedding(xy: Tensor, dims: int = 256) -> Tensor:
    """(…, 2) -> (…, dims): DAB-DETR's sine embedding of 2π·(x, y), y half first, sin / cos interleaved."""
    half = dims // 2
    index = torch.arange(half, dtype=torch.float32, device=xy.device)
    period = 10000 ** (2 * torch.div(index, 2, rounding_mode="floor") / half)

    def embed(v: Tensor) -> Tensor:
        angle = (v * 2 * math.pi)[..., None] / period
        return torch.stack([angle[..., 0::2].sin(), angle[..., 1::2].cos()], dim=-1).flatten(-2)

    return torch.cat([embed(xy[..., 1]), embed(xy[..., 0])], dim=-1)


class DecoderLayer(nn.Module):
    def __init__(self, c: SparsePerceptionConfig):
        super().__init__()
        e = c.embed_dims
        self.det_self_attn = InstanceAttention(2 * e, c.num_groups, c.dropout)
        self.map_self_attn = InstanceAttention(e, c.num_groups, c.dropout)
        self.ego_cross_attn = InstanceAttention(e, c.num_groups, c.dropout)
        self.norm_attn = nn.LayerNorm(e)

        def aggregation(keypoints: nn.Module) -> DeformableAggregation:
            return DeformableAggregation(e, c.num_groups, c.num_levels, c.num_views, keypoints, c.weight_dropout)

        self.det_aggregation = aggregation(BoxKeyPoints(e, c.det_fixed_points, c.det_learnable_points))
        self.map_aggregation = aggregation(PointKeyPoints(e, c.map_points, c.map_heights_m, c.map_learnable_points,
                                                          c.ground_height_m))
        self.ego_aggregation = aggregation(BoxKeyPoints(e, c.ego_fixed_points, c.ego_learnable_points))
        self.ffn = AsymmetricFFN(2 * e, e, c.ffn_ratio * e, c.dropout)
        self.norm_ffn = nn.LayerNorm(e)
        self.det_refine = BoxRefinement(e, c.num_classes)
        self.map_refine = PointRefinement(e, c.map_points, c.num_map_classes)
        self.ego_refine = EgoStatusRefinement(e, c.status_dims)

    def forward(self, det: Instances, map_: Instances, ego: Instances, cams: Cameras, decoder: UnifiedDecoder
                ) -> tuple[Instances, Instances, Instances, LayerPredictions]:
        # Graph attention: det attends over [feature, embedding] (2E) with value fc_before(feature).
        det_f = decoder.fc_after(self.det_self_attn(torch.cat([det.feature, det.embed], dim=-1),
                                                    decoder.fc_before(det.feature)))
        map_f = self.map_self_attn(map_.feature, map_.feature, query_pos=map_.embed)
        context = torch.cat([det_f, map_f], dim=1)
        ego_f = self.ego_cross_attn(ego.feature, context, query_pos=ego.embed, key=context,
                                    key_pos=torch.cat([det.embed, map_.embed], dim=1))
        det_f, map_f, ego_f = (self.norm_attn(f) for f in (det_f, map_f, ego_f))
        cam = (cams.maps, cams.projection, cams.image_wh)
        det_f = self.det_aggregation(det_f, det.anchor, det.embed, *cam)
        map_f = self.map_aggregation(map_f, map_.anchor, map_.embed, *cam)
        ego_f = self.ego_aggregation(ego_f, ego.anchor, ego.embed, *cam)
        det_f, map_f, ego_f = (self.norm_ffn(self.ffn(f)) for f in (det_f, map_f, ego_f))

        det_anchor, det_logits, det_quality = self.det_refine(det_f, det.anchor, det.embed, FIRST_FRAME_INTERVAL_S)
        map_anchor, map_logits = self.map_refine(map_f, map_.anchor, map_.embed)
        status = self.ego_refine(ego_f, ego.embed)[:, 0]
        det = Instances(det_f, det_anchor, decoder.box_encoder(det_anchor))
        map_ = Instances(map_f, map_anchor, decoder.point_encoder(map_anchor))
        ego = replace(ego, feature=ego_f)
        return det, map_, ego, LayerPredictions(det_anchor, det_logits, det_quality, map_anchor, map_logits, status)


@dataclass(frozen=True)
class Stage1:
    """Stage 1's last instances, the motion mode queries (B, N, M, E), motion token (B, N, E), its motion
    prediction (logits (B, N, M), trajectories (B, N, M, T, 2)) and every layer's predictions (for the losses)."""

    det: Instances
    map: Instances
    ego: Instances
    motion_queries: Tensor
    motion_token: Tensor
    motion_logits: Tensor
    motion_trajs: Tensor
    predictions: tuple[LayerPredictions, ...]


@dataclass(frozen=True)
class Stage2:
    """Every stage-2 layer's predictions and the last one's motion logits (B, N, M) and trajectories
    (B, N, M, T, 2) (displacements, LIDAR_TOP m)."""

    predictions: tuple[LayerPredictions, ...]
    motion_logits: Tensor
    motion_trajs: Tensor


class UnifiedDecoder(nn.Module):
    def __init__(self, c: SparsePerceptionConfig):
        super().__init__()
        self.config = c
        e = c.embed_dims
        self.box_encoder = BoxAnchorEncoder(c.box_encoder_dims)
        self.point_encoder = PointAnchorEncoder(e, c.map_points)
        self.motion_encoder = BoxAnchorEncoder(c.box_encoder_dims)
        self.fc_before = nn.Linear(e, 2 * e, bias=False)
        self.fc_after = nn.Linear(2 * e, e, bias=False)
        self.layers = nn.ModuleList(DecoderLayer(c) for _ in range(c.num_layers))
        self.motion_refine = nn.ModuleList(MotionRefinement(e, c.motion_steps) for _ in range(1 + c.num_stage2_layers))
        self.register_buffer("motion_anchor", default_motion_anchors(c.num_classes, c.motion_modes, c.motion_steps))

    def stage1(self, det: Instances, map_: Instances, ego: Instances, cams: Cameras) -> Stage1:
        predictions = []
        for layer in self.layers[:self.config.num_stage1_layers]:
            det, map_, ego, pred = layer(det, map_, ego, cams, self)
            predictions.append(pred)
        queries = self.motion_queries(det.anchor, predictions[-1].det_logits)
        motion_query = queries + (det.feature + det.embed)[:, :, None]
        logits, trajs = self.motion_refine[0](motion_query)
        best = logits.argmax(-1)[..., None, None].expand(-1, -1, 1, motion_query.shape[-1])
        token = motion_query.gather(2, best).squeeze(2)
        return Stage1(det, map_, ego, queries, token, logits, trajs, tuple(predictions))

    def motion_queries(self, det_anchor: Tensor, det_logits: Tensor) -> Tensor:
        """Each agent's class's motion anchors, rotated to its heading; their end points embedded (B, N, M, E)."""
        trajs = self.motion_anchor[det_logits.argmax(-1)]  # (B, N, M, T, 2)
        heading = det_anchor.detach()  # the rotation passes no gradient to the boxes, as in UniDriveVLA
        yaw = torch.atan2(heading[..., SIN], heading[..., COS])[..., None, None]
        cos, sin = yaw.cos(), yaw.sin()
        x, y = trajs[..., -1, 0], trajs[..., -1, 1]
        end = torch.stack([x * cos[..., 0] - y * sin[..., 0], x * sin[..., 0] + y * cos[..., 0]], dim=-1)
        return self.motion_encoder(position_sine_embedding(end))

    def stage2(self, first: Stage1, det_f: Tensor, map_f: Tensor, ego_f: Tensor, motion_f: Tensor, cams: Cameras
               ) -> Stage2:
        """Stage-1 anchors with the features P's output gives back (each (B, N, E))."""
        det, map_, ego = (replace(s, feature=f) for s, f in ((first.det, det_f), (first.map, map_f), (first.ego, ego_f)))
        predictions = []
        for i, layer in enumerate(self.layers[self.config.num_stage1_layers:]):
            det, map_, ego, pred = layer(det, map_, ego, cams, self)
            predictions.append(pred)
            query = first.motion_queries + (det.feature + det.embed + motion_f)[:, :, None]
            motion_logits, motion_trajs = self.motion_refine[1 + i](query)
        return Stage2(tuple(predictions), motion_logits, motion_trajs)
