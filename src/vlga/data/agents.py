"""nuScenes annotations -> agents in the current LIDAR_TOP frame (box layout: `vlga.data.source.BOX_DIM`)."""

from __future__ import annotations

import numpy as np

from vlga.data.classes import CATEGORY_TO_DETECTION, CLASS_INDEX, LOW_VISIBILITY_TOKEN
from vlga.data.geometry import quat_to_rot, yaw_of
from vlga.data.source import BOX_DIM, Agents
from vlga.data.tables import NuScenesTables, Record

#: nuScenes devkit rule: no velocity from annotations further apart than this, seconds.
MAX_VELOCITY_GAP_S = 1.5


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


def boxes_in_frame(
    tables: NuScenesTables,
    annotations: list[Record],
    global_to_lidar: np.ndarray,
    instance_index: dict[str, int],
) -> Agents:
    """Global-frame annotations -> agents in the frame of ``global_to_lidar`` (4, 4).

    Ids come from ``instance_index`` (instance token -> index in the scene); agents 0-40 % visible are not
    ``visible``, as UniAD leaves them out of the occupancy.
    """
    if not annotations:
        return Agents(np.zeros((0, BOX_DIM), np.float32), np.zeros(0, np.int64), np.zeros(0, np.int64),
                      np.zeros(0, bool))
    velocity = np.stack([annotation_velocity(tables, a) for a in annotations]) @ global_to_lidar[:3, :3].T
    boxes = np.concatenate([_box_geometry(annotations, global_to_lidar), velocity[:, :2]], axis=1).astype(np.float32)
    labels = np.array(
        [CLASS_INDEX[CATEGORY_TO_DETECTION[tables.category_of(a)]] for a in annotations], dtype=np.int64
    )
    return Agents(
        boxes,
        labels,
        np.array([instance_index[a["instance_token"]] for a in annotations], dtype=np.int64),
        np.array([a.get("visibility_token", "") != LOW_VISIBILITY_TOKEN for a in annotations], dtype=bool),
    )


def _box_geometry(annotations: list[Record], global_to_lidar: np.ndarray) -> np.ndarray:
    """Annotations -> (M, 7) x, y, z, w, l, h, yaw in the frame of ``global_to_lidar`` (4, 4)."""
    center = np.array([a["translation"] for a in annotations], dtype=np.float64)
    size_wlh = np.array([a["size"] for a in annotations], dtype=np.float64)
    rot_global = quat_to_rot(np.array([a["rotation"] for a in annotations], dtype=np.float64))
    rot = global_to_lidar[:3, :3]
    return np.concatenate([center @ rot.T + global_to_lidar[:3, 3], size_wlh, yaw_of(rot @ rot_global)[:, None]],
                          axis=1)


def obstacle_boxes(
    tables: NuScenesTables, sample: Record, categories: tuple[str, ...], global_to_lidar: np.ndarray
) -> np.ndarray:
    """Every annotation of ``sample`` in ``categories`` (no point or visibility filter) -> (K, 9) float32 boxes
    in the frame of ``global_to_lidar``, velocity 0 (the collision check needs footprints only)."""
    annotations = [a for a in tables.annotations(sample) if tables.category_of(a) in categories]
    if not annotations:
        return np.zeros((0, BOX_DIM), np.float32)
    geometry = _box_geometry(annotations, global_to_lidar)
    return np.concatenate([geometry, np.zeros((len(geometry), BOX_DIM - 7))], axis=1).astype(np.float32)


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
