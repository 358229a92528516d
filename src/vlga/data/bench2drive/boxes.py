"""Agent boxes from a Bench2Drive annotation, in a vlga LIDAR frame: x, y, z, w, l, h, yaw, vx, vy.

Bench2Drive ``bounding_boxes`` entries give ``center`` (CARLA world, m), ``extent`` (*half* sizes along the
actor's forward, right and up axes), ``rotation`` ([roll, pitch, yaw] degrees) and, for vehicles, ``speed``
(m/s along the heading). Classes map onto nuScenes' detection classes so one label space serves both
datasets; traffic lights, signs and other props are dropped.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vlga.data.bench2drive.frames import carla_heading
from vlga.data.bench2drive.layout import Anno, field
from vlga.data.classes import CLASS_INDEX
from vlga.data.errors import DataError
from vlga.data.geometry import transform_points
from vlga.data.source import BOX_DIM, Agents

#: CARLA blueprint ``base_type`` -> detection class; emergency vehicles carry car/van/truck base types.
VEHICLE_BASE_TYPES: dict[str, str] = {
    "car": "car", "van": "car", "truck": "truck", "bus": "bus",
    "motorcycle": "motorcycle", "bicycle": "bicycle",
}
#: Bench2Drive's converter drops boxes this far above/below the ego; they are on other road levels.
MAX_HEIGHT_OFFSET_M = 10.0


def detection_class(npc: Anno) -> str | None:
    """The detection class of one ``bounding_boxes`` entry, or None for the ego and ignored actors."""
    kind = npc.get("class")
    if kind == "vehicle":
        return VEHICLE_BASE_TYPES.get(str(npc.get("base_type", "car")).lower(), "car")
    if kind == "walker":
        return "pedestrian"
    if kind == "traffic_sign" and "cone" in str(npc.get("type_id", "")):
        return "traffic_cone"
    return None


def world_centers(anno: Anno, path: Path) -> dict[int, np.ndarray]:
    """Actor id -> (3,) CARLA world box centre of every detection-class actor in the frame."""
    out = {}
    for i, npc in enumerate(field(anno, "bounding_boxes", path)):
        if detection_class(npc) is not None:
            center = field(npc, "center", path, f"bounding_boxes[{i}].")
            out[_actor_id(npc, path, i)] = np.asarray(center, dtype=np.float64)
    return out


def agent_boxes(anno: Anno, path: Path, world_to_lidar: np.ndarray, max_distance_m: float,
                previous_centers: dict[int, np.ndarray] | None = None, dt_s: float = 0.5) -> Agents:
    """Detection-class actors within ``max_distance_m`` (BEV) of the LiDAR, in ``world_to_lidar``'s frame.

    Ids are CARLA actor ids (unique within a route); every actor counts as visible (CARLA records no
    occlusion). Vehicles' velocity is their recorded speed along the heading; other actors' (Bench2Drive
    records 0 for pedestrians) is the centre displacement from ``previous_centers`` over ``dt_s``, 0 without
    one.
    """
    rows, labels, ids = [], [], []
    rot = world_to_lidar[:3, :3]
    for i, npc in enumerate(field(anno, "bounding_boxes", path)):
        name = detection_class(npc)
        if name is None:
            continue
        where = f"bounding_boxes[{i}]."
        center_w = np.asarray(field(npc, "center", path, where), dtype=np.float64)
        extent = np.asarray(field(npc, "extent", path, where), dtype=np.float64)
        rotation = np.asarray(field(npc, "rotation", path, where), dtype=np.float64)
        if center_w.shape != (3,) or extent.shape != (3,) or rotation.shape != (3,):
            raise DataError(f"{path}: '{where}center/extent/rotation' must have 3 values each")
        center = transform_points(world_to_lidar, center_w[None])[0]
        if np.hypot(center[0], center[1]) > max_distance_m or abs(center[2]) > MAX_HEIGHT_OFFSET_M:
            continue
        heading_w = carla_heading(rotation[2])
        heading = rot @ heading_w
        actor = _actor_id(npc, path, i)
        if npc.get("class") == "vehicle":
            velocity_w = float(npc.get("speed") or 0.0) * heading_w
        elif previous_centers is not None and actor in previous_centers:
            velocity_w = (center_w - previous_centers[actor]) / dt_s
        else:
            velocity_w = np.zeros(3)
        velocity = rot @ velocity_w
        rows.append([*center, 2 * extent[1], 2 * extent[0], 2 * extent[2],
                     np.arctan2(heading[1], heading[0]), velocity[0], velocity[1]])
        labels.append(CLASS_INDEX[name])
        ids.append(actor)
    return Agents(np.asarray(rows, dtype=np.float32).reshape(-1, BOX_DIM), np.asarray(labels, dtype=np.int64),
                  np.asarray(ids, dtype=np.int64), np.ones(len(ids), dtype=bool))


def _actor_id(npc: Anno, path: Path, index: int) -> int:
    try:
        return int(npc["id"])
    except (KeyError, TypeError, ValueError):
        raise DataError(f"{path}: 'bounding_boxes[{index}].id' is missing or not an integer actor id"
                        ) from None
