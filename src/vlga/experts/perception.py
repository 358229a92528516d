"""Perception expert P as UniDriveVLA builds it: image-derived sparse instances through Qwen3 MoT layers
(VLGA's only P: the paper inherits it, frozen, with UniDriveVLA's weights).

embed: U's shared raw vision levels and the camera geometry go through the sparse front end (feature fusion,
stage-1 unified decoder) to P's tokens det | map | occupancy | ego | motion. read: P's output, down-projected,
drives the stage-2 decoder layers: boxes, map polylines, motion and the ego status that the action expert's
without-ego-status protocol conditions on. Weights load from ``vlga convert-unidrivevla``'s perception file.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import torch
import torch.nn.functional as F
from torch import Tensor

from vlga import weights
from vlga.upstream.unidrivevla.aggregation import lidar_to_image
from vlga.upstream.unidrivevla.anchors import anchors_to_boxes
from vlga.upstream.unidrivevla.config import SparsePerceptionConfig
from vlga.upstream.unidrivevla.decoder import LayerPredictions
from vlga.conventions.ego_status import (
    check_layout,
    ego_status_from_batch,
    ego_status_weight,
    example_status_inputs,
)
from vlga.upstream.unidrivevla.front_end import SparseFrontEnd
from vlga.conventions.bev import OCC_GRID_SIZE
from vlga.experts.base import Expert, ExpertConfig, Stream
from vlga.heads.detection import box_residual
from vlga.heads.occupancy import OccupancyHead, occupancy_loss
from vlga.nn.set_loss import set_loss


@dataclass
class PerceptionConfig(ExpertConfig):
    """front_end: the sparse front end (sizes, key points, anchors). vision_source: the expert whose shared
    ``vision_levels`` feed it (U). occupancy_head: vlga's BEV occupancy head on the occupancy tokens (trained
    in the baseline stage; UniDriveVLA decodes them with an OccWorld VAE instead, which vlga does not carry, so
    a converted checkpoint needs ``false``). status_layout: the release whose ego-status values (``front_end.
    status_dims`` of them) the read-out predicts and is supervised with, ``nuscenes`` or ``bench2drive``
    (vlga.conventions.ego_status). checkpoint: this expert's weights (safetensors, vlga layout, as
    written by ``vlga convert-unidrivevla``), loaded strictly (whether they train is ``model.stage``'s decision)."""

    #: Keys of the learned-query P vlga carried before this one (removed, CHANGELOG) -> what replaces them.
    removed_keys: ClassVar[dict[str, str]] = {
        "num_agent_queries": "P's agents are the sparse front end's anchors, use front_end.num_det",
        "num_map_queries": "P's map instances are the sparse front end's, use front_end.num_map",
        "num_occupancy_queries": "P's occupancy queries are the sparse front end's, use front_end.num_occ",
        "num_ego_queries": "the sparse front end has one ego instance",
        "num_classes": "use front_end.num_classes",
        "num_map_classes": "use front_end.num_map_classes",
        "num_map_points": "use front_end.map_points",
    }

    sees: list[str] = field(default_factory=lambda: ["understanding"])
    front_end: SparsePerceptionConfig = field(default_factory=SparsePerceptionConfig)
    vision_source: str = "understanding"
    occupancy_head: bool = True
    occupancy_cells_per_query: int = 2
    cls_weight: float = 2.0
    reg_weight: float = 0.25
    status_layout: str = "nuscenes"
    checkpoint: str | None = None


class PerceptionExpert(Expert):
    Config = PerceptionConfig
    loss_names = ("detection", "map", "occupancy", "ego_status")
    static_parts = ("front_end.encode",)  # the vision levels, cameras and queries: fixed by the rig

    def __init__(self, config: PerceptionConfig):
        check_layout(config.status_layout, "perception.status_layout", config.front_end.status_dims,
                     "perception.front_end.status_dims")
        super().__init__(config)
        c = config.front_end
        self.front_end = SparseFrontEnd(c, config.hidden_size)
        self.occupancy_head = None
        if config.occupancy_head:
            if not c.num_occ:
                raise ValueError("occupancy_head needs occupancy queries (front_end.num_occ > 0)")
            self.occupancy_head = OccupancyHead(config.hidden_size, c.num_occ, config.occupancy_cells_per_query)
            if OCC_GRID_SIZE % self.occupancy_head.grid_size:
                raise ValueError(f"front_end.num_occ / occupancy_cells_per_query give a "
                                 f"{self.occupancy_head.grid_size}-cell grid, which does not divide the "
                                 f"{OCC_GRID_SIZE}-cell occupancy labels")
        if config.checkpoint:
            weights.load(self, weights.read_file(config.checkpoint), f"perception.checkpoint {config.checkpoint}")

    def external_weights(self) -> dict[str, str]:
        return {"": self.config.checkpoint} if self.config.checkpoint else {}

    # --- inputs and outputs -------------------------------------------------------------------------
    def embed(self, batch: Mapping[str, Any], upstream: Mapping[str, Mapping[str, Tensor]]) -> Stream:
        """upstream[vision_source]: vision_levels (B, V, levels, gh·gw, C), vision_grid (gh, gw, merge); batch:
        images (B, V, 3, H, W), intrinsics (B, V, 3, 3), cam_to_lidar (B, V, 4, 4) -> Stream of P's tokens.

        extras["front_end"]: the cameras and stage-1 instances the read-out continues from."""
        c, source = self.config.front_end, self.config.vision_source
        shared = upstream.get(source, {})
        if "vision_levels" not in shared:
            raise KeyError(f"perception: needs upstream['{source}']['vision_levels'] (the VLM's raw vision "
                           f"levels); list '{source}' before perception and in its sees")
        levels = shared["vision_levels"]
        if levels.shape[2] != c.num_levels or levels.shape[-1] != c.vision_dim:
            raise ValueError(f"perception: '{source}' shares {levels.shape[2]} vision levels of width "
                             f"{levels.shape[-1]}; front_end expects num_levels {c.num_levels}, vision_dim "
                             f"{c.vision_dim}")
        gh, gw, merge = (int(v) for v in shared["vision_grid"])
        images = batch["images"]
        projection = lidar_to_image(batch["intrinsics"].float(), batch["cam_to_lidar"].float())
        image_wh = projection.new_tensor([images.shape[-1], images.shape[-2]]).expand(*projection.shape[:2], 2)
        tokens, state = self.front_end.encode(levels.float(), (gh, gw), merge, projection, image_wh)
        valid = torch.ones(tokens.shape[:2], dtype=torch.bool, device=tokens.device)
        return Stream(tokens, valid, extras={"front_end": state})

    def read(self, hidden: Tensor, stream: Stream, batch: Mapping[str, Any]) -> dict[str, Tensor]:
        """hidden (B, N, D) -> agent_logits (B, Na, C), agent_boxes (B, Na, 9) (vlga layout), agent_anchors
        (B, Na, 11), agent_quality (B, Na, 2), map_logits (B, Nm, Cm), map_points (B, Nm, P, 2), ego_status
        (B, 6) (see vlga.conventions.ego_status), motion_logits (B, Na, M), motion_trajs
        (B, Na, M, T, 2), occupancy_logits (B, G, G) with the occupancy head; LIDAR_TOP, metres. stage1_*: the
        quality and motion of the decoder's stage 1 (before the MoT), which UniDriveVLA's losses also read."""
        state = stream.extras["front_end"]
        stage2, occ = self.front_end.decode(hidden, state)
        last = stage2.predictions[-1]
        out = {"hidden": hidden, **self._predictions(last), "motion_logits": stage2.motion_logits,
               "motion_trajs": stage2.motion_trajs, "stage1_agent_quality": state.stage1.predictions[-1].det_quality,
               "stage1_motion_logits": state.stage1.motion_logits, "stage1_motion_trajs": state.stage1.motion_trajs}
        if self.occupancy_head is not None:
            out["occupancy_logits"] = self.occupancy_head(occ)
        return out

    def _predictions(self, p: LayerPredictions) -> dict[str, Tensor]:
        return {"agent_logits": p.det_logits, "agent_boxes": anchors_to_boxes(p.det_anchor),
                "agent_anchors": p.det_anchor, "agent_quality": p.det_quality, "map_logits": p.map_logits,
                "map_points": self.front_end.polylines(p.map_anchor), "ego_status": p.ego_status}

    def loss(self, outputs: Mapping[str, Tensor], stream: Stream, batch: Mapping[str, Any]) -> dict[str, Tensor]:
        """Each loss runs when its labels are in the batch, on the last layer of each decoder stage: Hungarian
        set losses for boxes and polylines (map labels are optional: gt_map_pts (B, M, P, 2), gt_map_labels,
        gt_map_mask), L1 on the ego status (abnormal readings weighted 0, averaged over all entries, as
        mmdet's weighted L1), BCE on occupancy."""
        stages = (self._predictions(stream.extras["front_end"].stage1.predictions[-1]), outputs)
        c, losses = self.config, {}
        if "gt_boxes" in batch:
            losses["detection"] = sum(
                set_loss(o["agent_logits"], o["agent_boxes"], batch["gt_labels"], batch["gt_boxes"],
                         batch["gt_boxes_mask"].bool(), c.cls_weight, c.reg_weight, box_residual) for o in stages)
        if "gt_map_pts" in batch:
            pts = batch["gt_map_pts"]
            mask = batch.get("gt_map_mask", torch.ones(pts.shape[:2], dtype=torch.bool, device=pts.device))
            losses["map"] = sum(
                set_loss(o["map_logits"], o["map_points"].flatten(2), batch["gt_map_labels"], pts.flatten(2),
                         mask.bool(), c.cls_weight, c.reg_weight) for o in stages)
        if "occupancy" in batch and "occupancy_logits" in outputs:
            losses["occupancy"] = occupancy_loss(outputs["occupancy_logits"], batch["occupancy"][:, 0])
        if "ego_accel" in batch:
            target = ego_status_from_batch(batch, c.status_layout, c.front_end.status_dims)
            weight = ego_status_weight(target, c.status_layout)
            losses["ego_status"] = sum((F.l1_loss(o["ego_status"].float(), target, reduction="none") * weight
                                        ).mean() for o in stages)
        return losses

    # --- contract helpers ---------------------------------------------------------------------------
    def example_upstream(self, batch_size: int, generator: torch.Generator) -> dict[str, dict[str, Tensor]]:
        """Raw vision levels of a 2×3-token (4×6-patch) view, as U shares them."""
        c = self.config.front_end
        levels = torch.randn(batch_size, c.num_views, c.num_levels, 24, c.vision_dim, generator=generator)
        return {self.config.vision_source: {"vision_levels": levels, "vision_grid": torch.tensor([4, 6, 2])}}

    def example_batch(self, batch_size: int, generator: torch.Generator) -> dict[str, Any]:
        """Six outward-looking 96×64 cameras, three agent boxes (one padded), two polylines, status, occupancy."""
        b, m, c = batch_size, 3, self.config.front_end
        yaw = torch.arange(c.num_views) * (2 * torch.pi / c.num_views)
        cam_to_lidar = torch.zeros(c.num_views, 4, 4)
        # camera x right, y down, z forward -> LIDAR_TOP x right, y forward, z up, turned by yaw
        cam_to_lidar[:, 0, 0], cam_to_lidar[:, 1, 0] = yaw.cos(), yaw.sin()
        cam_to_lidar[:, 0, 2], cam_to_lidar[:, 1, 2] = -yaw.sin(), yaw.cos()
        cam_to_lidar[:, 2, 1], cam_to_lidar[:, 2, 3], cam_to_lidar[:, 3, 3] = -1.0, 1.6, 1.0
        intrinsics = torch.tensor([[40.0, 0.0, 48.0], [0.0, 40.0, 32.0], [0.0, 0.0, 1.0]])
        boxes = torch.randn(b, m, 9, generator=generator) * 10
        boxes[..., 3:6] = boxes[..., 3:6].abs() + 0.5
        return {
            "images": torch.rand(b, c.num_views, 3, 64, 96, generator=generator),
            "intrinsics": intrinsics.expand(b, c.num_views, 3, 3).clone(),
            "cam_to_lidar": cam_to_lidar.expand(b, -1, -1, -1).clone(),
            "gt_boxes": boxes,
            "gt_labels": torch.randint(0, c.num_classes, (b, m), generator=generator),
            "gt_boxes_mask": torch.tensor([True, True, False]).expand(b, m).clone(),
            "gt_map_pts": torch.randn(b, 2, c.map_points, 2, generator=generator) * 10,
            "gt_map_labels": torch.randint(0, c.num_map_classes, (b, 2), generator=generator),
            "occupancy": (torch.rand(b, 6, 200, 200, generator=generator) > 0.9).to(torch.uint8),
            "ego_accel": torch.randn(b, 2, generator=generator),
            "ego_yaw_rate": 0.1 * torch.randn(b, generator=generator),
            **example_status_inputs(b, generator, self.config.status_layout, self.config.front_end.status_dims),
        }
