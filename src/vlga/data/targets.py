"""Targets derived the same way for every source: command, BEV footprints, occupancy, tracked future boxes."""

from __future__ import annotations

import numpy as np

from vlga.conventions.bev import OCC_GRID_SIZE, OCC_MISSING, rasterize_occupancy
from vlga.conventions.horizon import LEFT, RIGHT, STRAIGHT
from vlga.data.classes import CLASS_INDEX, OCCUPANCY_CLASSES
from vlga.data.source import BOX_DIM, Agents

#: Lateral offset of the last valid future waypoint that makes the command a turn (UniAD/VAD), metres.
COMMAND_THRESHOLD_M = 2.0

_OCC_CLASS_IDS = np.array([CLASS_INDEX[c] for c in OCCUPANCY_CLASSES])


def driving_command(fut_traj_m: np.ndarray, fut_mask: np.ndarray) -> int:
    """(T, 2) future waypoints + (T,) validity -> 0 right (x >= 2 m), 1 left (x <= -2 m), 2 straight.

    Uses the last valid waypoint; with none valid the command is straight. This is nuScenes' convention
    (UniAD/VAD); a source that records the route command the policy gets when driving passes that instead
    (Bench2Drive: `vlga.data.bench2drive.commands.three_way_command`, the agent's mapping).
    """
    valid = np.flatnonzero(fut_mask)
    if valid.size == 0:
        return STRAIGHT
    x_m = float(fut_traj_m[valid[-1], 0])
    if x_m >= COMMAND_THRESHOLD_M:
        return RIGHT
    if x_m <= -COMMAND_THRESHOLD_M:
        return LEFT
    return STRAIGHT


def bev_corners(boxes: np.ndarray) -> np.ndarray:
    """(M, 9) boxes -> (M, 4, 2) footprint corners: front-left, front-right, back-right, back-left.

    Length runs along the box heading (yaw), width across it, as nuScenes sizes are (w, l, h).
    """
    half_l, half_w, yaw = boxes[:, 4] / 2, boxes[:, 3] / 2, boxes[:, 6]
    local = np.stack(
        [
            np.stack([half_l, half_w], -1),
            np.stack([half_l, -half_w], -1),
            np.stack([-half_l, -half_w], -1),
            np.stack([-half_l, half_w], -1),
        ],
        axis=1,
    )
    cos, sin = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x = local[..., 0] * cos - local[..., 1] * sin + boxes[:, None, 0]
    y = local[..., 0] * sin + local[..., 1] * cos + boxes[:, None, 1]
    return np.stack([x, y], axis=-1)


def occupancy(agents: Agents) -> np.ndarray:
    """Visible footprints of UniAD's vehicle classes in one frame -> (200, 200) uint8 grid (UniAD layout)."""
    keep = np.isin(agents.labels, _OCC_CLASS_IDS) & agents.visible
    return rasterize_occupancy(bev_corners(agents.boxes[keep]))


def collision_occupancy(occupancy: np.ndarray, obstacles: list[np.ndarray | None]) -> np.ndarray:
    """(T, 200, 200) occupancy + each future step's (K, 9) obstacle boxes (None: the step does not exist) ->
    the grid the planning collision check scores against: the occupancy with the obstacles' footprints added.
    Every obstacle box counts, whatever its visibility: the check is about the world, not what a sensor saw."""
    grid = occupancy.copy()
    for step, boxes in enumerate(obstacles):
        if boxes is not None and len(boxes):
            grid[step] |= rasterize_occupancy(bev_corners(boxes))
    return grid


def agent_targets(now: Agents, future: list[Agents | None]) -> dict[str, np.ndarray]:
    """Current agents, the same instances at each future keyframe (current frame), future occupancy.

    -> gt_boxes (M, 9), gt_labels (M,), gt_instance (M,), gt_fut_boxes (T, M, 9), gt_fut_boxes_mask (T, M),
    occupancy (T, 200, 200) with `OCC_MISSING` where the future keyframe does not exist.
    """
    steps, m = len(future), len(now.ids)
    fut_boxes = np.zeros((steps, m, BOX_DIM), dtype=np.float32)
    fut_mask = np.zeros((steps, m), dtype=bool)
    grid = np.full((steps, OCC_GRID_SIZE, OCC_GRID_SIZE), OCC_MISSING, dtype=np.uint8)
    slot = {int(instance): i for i, instance in enumerate(now.ids)}
    for step, later in enumerate(future):
        if later is None:
            continue
        for j, instance in enumerate(later.ids):
            if int(instance) in slot:
                fut_boxes[step, slot[int(instance)]] = later.boxes[j]
                fut_mask[step, slot[int(instance)]] = True
        grid[step] = occupancy(later)
    return {
        "gt_boxes": now.boxes,
        "gt_labels": now.labels,
        "gt_instance": now.ids,
        "gt_fut_boxes": fut_boxes,
        "gt_fut_boxes_mask": fut_mask,
        "occupancy": grid,
    }
