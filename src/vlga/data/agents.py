"""Agent boxes in the current LIDAR_TOP frame: x, y, z, w, l, h, yaw, vx, vy, plus class and instance."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vlga.data.classes import CATEGORY_TO_DETECTION, CLASS_INDEX
from vlga.data.geometry import quat_to_rot, yaw_of
from vlga.data.tables import NuScenesTables, Record

BOX_DIM = 9
#: nuScenes devkit rule: no velocity from annotations further apart than this, seconds.
MAX_VELOCITY_GAP_S = 1.5


@dataclass(frozen=True)
class Boxes:
    """(M, 9) float32 boxes, (M,) int64 class index, (M,) instance tokens, (M,) visibility tokens."""

    boxes: np.ndarray
    labels: np.ndarray
    instance_tokens: list[str]
    visibility: list[str]


def detection_annotations(tables: NuScenesTables, sample: Record, min_points: int) -> list[Record]:
    """Annotations of ``sample`` in a detection class with at least ``min_points`` LiDAR + radar returns."""
    out = []
    for ann in tables.annotations(sample):
        if tables.category_of(ann) not in CATEGORY_TO_DETECTION:
            continue
        if ann.get("num_lidar_pts", 0) + ann.get("num_radar_pts", 0) < min_points:
            continue
        out.append(ann)
    return out


def boxes_in_frame(tables: NuScenesTables, annotations: list[Record], global_to_lidar: np.ndarray) -> Boxes:
    """Global-frame annotations -> boxes in the frame of ``global_to_lidar`` (4, 4)."""
    if not annotations:
        return Boxes(np.zeros((0, BOX_DIM), np.float32), np.zeros(0, np.int64), [], [])
    center = np.array([a["translation"] for a in annotations], dtype=np.float64)
    size_wlh = np.array([a["size"] for a in annotations], dtype=np.float64)
    rot_global = quat_to_rot(np.array([a["rotation"] for a in annotations], dtype=np.float64))
    rot = global_to_lidar[:3, :3]
    center_l = center @ rot.T + global_to_lidar[:3, 3]
    yaw = yaw_of(rot @ rot_global)
    velocity = np.stack([annotation_velocity(tables, a) for a in annotations]) @ rot.T
    boxes = np.concatenate([center_l, size_wlh, yaw[:, None], velocity[:, :2]], axis=1).astype(np.float32)
    labels = np.array(
        [CLASS_INDEX[CATEGORY_TO_DETECTION[tables.category_of(a)]] for a in annotations], dtype=np.int64
    )
    return Boxes(
        boxes,
        labels,
        [a["instance_token"] for a in annotations],
        [a.get("visibility_token", "") for a in annotations],
    )


def annotation_velocity(tables: NuScenesTables, ann: Record) -> np.ndarray:
    """(3,) global velocity m/s from the neighbouring annotations of the instance; 0 when unknown."""
    prev = tables.get("sample_annotation", ann["prev"]) if ann["prev"] else ann
    nxt = tables.get("sample_annotation", ann["next"]) if ann["next"] else ann
    if prev is nxt:
        return np.zeros(3)
    dt = 1e-6 * (
        tables.get("sample", nxt["sample_token"])["timestamp"]
        - tables.get("sample", prev["sample_token"])["timestamp"]
    )
    # A neighbour on both sides doubles the span the devkit allows.
    limit = MAX_VELOCITY_GAP_S * (2 if ann["prev"] and ann["next"] else 1)
    if dt <= 0 or dt > limit:
        return np.zeros(3)
    return (np.asarray(nxt["translation"]) - np.asarray(prev["translation"])) / dt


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
