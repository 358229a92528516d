"""nuScenes detection classes and the mapping from the 23 annotation category names onto them."""

from __future__ import annotations

#: The 10 classes of the nuScenes detection benchmark, in the mmdet3d/UniAD order.
DETECTION_CLASSES: tuple[str, ...] = (
    "car",
    "truck",
    "construction_vehicle",
    "bus",
    "trailer",
    "barrier",
    "motorcycle",
    "bicycle",
    "pedestrian",
    "traffic_cone",
)

#: nuScenes category name -> detection class; categories absent here (animals, debris, ...) are dropped.
CATEGORY_TO_DETECTION: dict[str, str] = {
    "vehicle.car": "car",
    "vehicle.truck": "truck",
    "vehicle.construction": "construction_vehicle",
    "vehicle.bus.bendy": "bus",
    "vehicle.bus.rigid": "bus",
    "vehicle.trailer": "trailer",
    "movable_object.barrier": "barrier",
    "vehicle.motorcycle": "motorcycle",
    "vehicle.bicycle": "bicycle",
    "human.pedestrian.adult": "pedestrian",
    "human.pedestrian.child": "pedestrian",
    "human.pedestrian.construction_worker": "pedestrian",
    "human.pedestrian.police_officer": "pedestrian",
    "movable_object.trafficcone": "traffic_cone",
}

#: Classes rasterised into the planning occupancy: UniAD's `GenerateOccFlowLabels` vehicle set,
#: which includes the two-wheelers.
OCCUPANCY_CLASSES: tuple[str, ...] = (
    "car",
    "truck",
    "construction_vehicle",
    "bus",
    "trailer",
    "motorcycle",
    "bicycle",
)

#: nuScenes visibility token for 0-40 % visible; UniAD drops these from the occupancy.
LOW_VISIBILITY_TOKEN = "1"

CLASS_INDEX: dict[str, int] = {name: i for i, name in enumerate(DETECTION_CLASSES)}
