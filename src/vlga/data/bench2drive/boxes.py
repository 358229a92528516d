"""Agent boxes from a Bench2Drive annotation, in a vlga LIDAR frame: x, y, z, w, l, h, yaw, vx, vy.

Bench2Drive ``bounding_boxes`` entries give ``center`` (CARLA world, m), ``location`` (the actor origin),
``extent`` (*half* sizes along the actor's forward, right and up axes), ``rotation`` ([roll, pitch, yaw]
degrees), ``distance`` (BEV metres from the ego's origin to the actor's) and, for vehicles, ``speed`` (m/s
along the heading). Filters and velocities follow Bench2DriveZoo's converter (``prepare_B2D.py``): an
actor counts within ``max_distance_m`` by its recorded ``distance``, and not when its origin is more than
10 m above or below the ego's; walkers' speed (recorded as 0) is their centre's BEV displacement over the
previous recorded frame (0.1 s), along their heading; given the frame's depth cameras, a box the zoo's
visibility test rejects (`visibility.py`) is dropped, now and at every future keyframe.

Where vlga differs from the zoo, on purpose:

* Classes are nuScenes' detection classes (`vlga.data.classes`), the label space of UniDriveVLA's frozen
  perception expert, so traffic lights and signs (no such class) are dropped and buses and motorcycles
  keep their class (the zoo's list has neither, so it ignores them); CARLA vans are cars, warning boards
  and cones traffic cones, as in the zoo.
* Future boxes are tracked at the box centre, not the actor origin: they are the same boxes the
  occupancy is rasterised from and the motion targets start at the current box centre, so an
  actor-origin future would offset every target by the box's offset from its origin.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vlga.data.bench2drive.frames import carla_heading
from vlga.data.bench2drive.layout import Anno, field
from vlga.data.bench2drive.visibility import DepthView, box_corners, is_visible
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
#: ``type_id`` words of the ``traffic_sign`` props the zoo labels traffic cones: cones and warning boards.
CONE_PROPS = ("cone", "warning")


def detection_class(npc: Anno) -> str | None:
    """The detection class of one ``bounding_boxes`` entry, or None for the ego and ignored actors."""
    kind = npc.get("class")
    if kind == "vehicle":
        return VEHICLE_BASE_TYPES.get(str(npc.get("base_type", "car")).lower(), "car")
    if kind == "walker":
        return "pedestrian"
    if kind == "traffic_sign" and any(word in str(npc.get("type_id", "")) for word in CONE_PROPS):
        return "traffic_cone"
    return None


def _ego_location(anno: Anno, path: Path) -> np.ndarray:
    """(3,) CARLA world origin of the ego actor (its ``bounding_boxes`` entry)."""
    for i, npc in enumerate(field(anno, "bounding_boxes", path)):
        if npc.get("class") == "ego_vehicle":
            return np.asarray(field(npc, "location", path, f"bounding_boxes[{i}]."), dtype=np.float64)
    raise DataError(f"{path}: no 'ego_vehicle' entry in 'bounding_boxes'")


def _in_range(npc: Anno, ego: np.ndarray, max_distance_m: float, path: Path, where: str) -> bool:
    """The zoo's range test: recorded BEV ``distance`` between origins, and origin heights within 10 m."""
    location = np.asarray(field(npc, "location", path, where), dtype=np.float64)
    distance = npc.get("distance")
    distance = float(np.hypot(*(location - ego)[:2])) if distance is None else float(distance)
    return distance <= max_distance_m and abs(location[2] - ego[2]) <= MAX_HEIGHT_OFFSET_M


def world_centers(anno: Anno, path: Path) -> dict[int, np.ndarray]:
    """Actor id -> (3,) CARLA world box centre of every detection-class actor in the frame."""
    out = {}
    for i, npc in enumerate(field(anno, "bounding_boxes", path)):
        if detection_class(npc) is not None:
            center = field(npc, "center", path, f"bounding_boxes[{i}].")
            out[_actor_id(npc, path, i)] = np.asarray(center, dtype=np.float64)
    return out


def agent_boxes(anno: Anno, path: Path, world_to_lidar: np.ndarray, max_distance_m: float,
                previous_centers: dict[int, np.ndarray] | None = None, dt_s: float = 0.1,
                depth_views: list[DepthView] | None = None) -> Agents:
    """This frame's detection-class actors within ``max_distance_m`` of its ego, in ``world_to_lidar``'s
    frame.

    Ids are CARLA actor ids (unique within a route). With ``depth_views`` only the boxes the zoo's
    visibility test passes are kept; every kept box counts as visible. Vehicles' velocity is their
    recorded speed along the heading; other actors' is their centre's BEV displacement from
    ``previous_centers`` (the frame ``dt_s`` before) over ``dt_s``, along the heading, 0 without one.
    """
    rows, labels, ids = [], [], []
    rot = world_to_lidar[:3, :3]
    ego = _ego_location(anno, path)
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
        if not _in_range(npc, ego, max_distance_m, path, where):
            continue
        corners = box_corners(center_w, extent, rotation[2])
        if depth_views is not None and not is_visible(corners, depth_views):
            continue
        center = transform_points(world_to_lidar, center_w[None])[0]
        heading_w = carla_heading(rotation[2])
        heading = rot @ heading_w
        actor = _actor_id(npc, path, i)
        if npc.get("class") == "vehicle":
            speed = float(npc.get("speed") or 0.0)
        elif previous_centers is not None and actor in previous_centers:
            speed = float(np.hypot(*(center_w - previous_centers[actor])[:2])) / dt_s
        else:
            speed = 0.0
        velocity = rot @ (speed * heading_w)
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
