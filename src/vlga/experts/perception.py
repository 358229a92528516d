"""Perception expert P: learned agent / map / occupancy / ego queries and their heads (UniDriveVLA layout).

A variant kept for the benchmark model; the paper's P, image-derived as UniDriveVLA's and loadable from its
checkpoints, is ``unidrivevla_perception`` (vlga.experts.unidrivevla_perception)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import torch
from einops import repeat
from torch import Tensor, nn

from vlga import weights
from vlga.conventions.bev import OCC_GRID_SIZE
from vlga.conventions.horizon import NUM_COMMANDS, NUM_FUTURE_STEPS
from vlga.experts.base import Expert, ExpertConfig, Stream
from vlga.heads.detection import DetectionHead, box_residual
from vlga.heads.ego_status import EgoStatusHead, ego_status_loss
from vlga.heads.map import MapHead
from vlga.heads.occupancy import OccupancyHead, occupancy_loss
from vlga.nn.set_loss import set_loss


@dataclass
class PerceptionConfig(ExpertConfig):
    """Query counts: UniDriveVLA uses 900 agents, 100 map, 625 occupancy (25×25), 1 ego; defaults are tiny.

    checkpoint: safetensors weights of this expert's state_dict, loaded strictly (whether they train is
    ``model.stage``'s decision).
    occupancy_cells_per_query: each occupancy query predicts an r×r block of the coarse BEV grid.
    """

    sees: list[str] = field(default_factory=lambda: ["understanding"])
    num_agent_queries: int = 16
    num_map_queries: int = 8
    num_occupancy_queries: int = 16
    num_ego_queries: int = 1
    num_classes: int = 10
    num_map_classes: int = 3
    num_map_points: int = 20
    occupancy_cells_per_query: int = 2
    cls_weight: float = 2.0
    reg_weight: float = 0.25
    checkpoint: str | None = None


def batch_size_of(batch: Mapping[str, Any], who: str) -> int:
    for value in batch.values():
        if isinstance(value, Tensor) and value.ndim >= 1:
            return value.shape[0]
    raise ValueError(f"{who}: the batch holds no tensor to take the batch size from")


class PerceptionExpert(Expert):
    Config = PerceptionConfig
    loss_names = ("detection", "map", "occupancy", "ego_status")

    def __init__(self, config: PerceptionConfig):
        super().__init__(config)
        if config.num_ego_queries < 1:
            raise ValueError("num_ego_queries must be >= 1: the ego-status head reads the first ego query")
        self.counts = (
            config.num_agent_queries,
            config.num_map_queries,
            config.num_occupancy_queries,
            config.num_ego_queries,
        )
        self.queries = nn.Parameter(0.02 * torch.randn(sum(self.counts), config.hidden_size))
        d = config.hidden_size
        self.detection_head = DetectionHead(d, config.num_classes)
        self.map_head = MapHead(d, config.num_map_classes, config.num_map_points)
        self.occupancy_head = OccupancyHead(d, config.num_occupancy_queries, config.occupancy_cells_per_query)
        self.ego_status_head = EgoStatusHead(d)
        cells = self.occupancy_head.grid_size
        if OCC_GRID_SIZE % cells:
            raise ValueError(
                f"num_occupancy_queries / occupancy_cells_per_query give a {cells}-cell grid, which does not "
                f"divide the {OCC_GRID_SIZE}-cell occupancy labels"
            )
        if config.checkpoint:
            weights.load(self, weights.read_file(config.checkpoint), f"perception.checkpoint {config.checkpoint}")

    def external_weights(self) -> dict[str, str]:
        return {"": self.config.checkpoint} if self.config.checkpoint else {}

    def embed(self, batch: Mapping[str, Any], upstream: Mapping[str, Mapping[str, Tensor]]) -> Stream:
        b = batch_size_of(batch, "perception")
        tokens = repeat(self.queries, "n d -> b n d", b=b)
        valid = torch.ones(tokens.shape[:2], dtype=torch.bool, device=tokens.device)
        return Stream(tokens, valid)

    def read(self, hidden: Tensor, stream: Stream, batch: Mapping[str, Any]) -> dict[str, Tensor]:
        """hidden (B, N, D) -> agent_logits (B, Na, C), agent_boxes (B, Na, 9), map_logits (B, Nm, Cm),
        map_points (B, Nm, P, 2), occupancy_logits (B, G, G), ego_velocity (B, 2), ego_accel (B, 2),
        ego_command_logits (B, 3); all LIDAR_TOP, metres."""
        agents, map_q, occ, ego = hidden.split(self.counts, dim=1)
        agent_logits, agent_boxes = self.detection_head(agents)
        map_logits, map_points = self.map_head(map_q)
        return {
            "hidden": hidden,
            "agent_logits": agent_logits,
            "agent_boxes": agent_boxes,
            "map_logits": map_logits,
            "map_points": map_points,
            "occupancy_logits": self.occupancy_head(occ),
            **self.ego_status_head(ego[:, 0]),
        }

    def loss(
        self, outputs: Mapping[str, Tensor], stream: Stream, batch: Mapping[str, Any]
    ) -> dict[str, Tensor]:
        """Each loss runs when its labels are in the batch. Map labels are optional in the data: gt_map_pts
        (B, M, P, 2) m, gt_map_labels (B, M) and optionally gt_map_mask (B, M); the rest are standard keys."""
        c, losses = self.config, {}
        if "gt_boxes" in batch:
            losses["detection"] = set_loss(
                outputs["agent_logits"],
                outputs["agent_boxes"],
                batch["gt_labels"],
                batch["gt_boxes"],
                batch["gt_boxes_mask"].bool(),
                c.cls_weight,
                c.reg_weight,
                box_residual,
            )
        if "gt_map_pts" in batch:
            pts = batch["gt_map_pts"]
            mask = batch.get("gt_map_mask", torch.ones(pts.shape[:2], dtype=torch.bool, device=pts.device))
            losses["map"] = set_loss(
                outputs["map_logits"],
                outputs["map_points"].flatten(2),
                batch["gt_map_labels"],
                pts.flatten(2),
                mask.bool(),
                c.cls_weight,
                c.reg_weight,
            )
        if "occupancy" in batch:
            losses["occupancy"] = occupancy_loss(outputs["occupancy_logits"], batch["occupancy"][:, 0])
        if "ego_velocity" in batch:
            losses["ego_status"] = ego_status_loss(
                outputs, batch["ego_velocity"], batch["ego_accel"], batch["command"]
            )
        return losses

    def example_batch(self, batch_size: int, generator: torch.Generator) -> dict[str, Any]:
        """Three agent boxes (one padded), two map polylines, a 200×200 occupancy frame, ego status."""
        b, m, c = batch_size, 3, self.config
        boxes = torch.randn(b, m, 9, generator=generator) * 10
        grid = (b, NUM_FUTURE_STEPS, OCC_GRID_SIZE, OCC_GRID_SIZE)
        occupancy = (torch.rand(grid, generator=generator) > 0.9).to(torch.uint8)
        return {
            "gt_boxes": boxes,
            "gt_labels": torch.randint(0, c.num_classes, (b, m), generator=generator),
            "gt_boxes_mask": torch.tensor([True, True, False]).expand(b, m).clone(),
            "gt_map_pts": torch.randn(b, 2, c.num_map_points, 2, generator=generator) * 10,
            "gt_map_labels": torch.randint(0, c.num_map_classes, (b, 2), generator=generator),
            "occupancy": occupancy,
            "ego_velocity": torch.randn(b, 2, generator=generator),
            "ego_accel": torch.randn(b, 2, generator=generator),
            "command": torch.randint(0, NUM_COMMANDS, (b,), generator=generator),
        }
