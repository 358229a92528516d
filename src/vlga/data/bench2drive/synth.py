"""A tiny Bench2Drive-format route with analytic ego motion, for tests.

The ego drives at constant speed on a circle of CARLA yaw rate ``yaw_rate_dps`` (0 = straight; positive =
turning right, clockwise seen from above, as CARLA's left-handed world has it). Two actors: a car that
keeps 10 m ahead of the ego on its heading at its speed, and a pedestrian that starts 8 m ahead and 3 m
right of the ego and walks along CARLA +x (its heading) from rest at ``pedestrian_accel_mps2``. The LiDAR
"sees" a vertical wall 12 m ahead of the ego (ego frame) plus a ground ring, so pointmaps are known.
Files follow the release layout: ``anno/NNNNN.json.gz``, ``camera/rgb_*/NNNNN.jpg``, ``lidar/NNNNN.npy``,
and ``camera/depth_*/NNNNN.png`` with nothing nearer than 255 m (no box is occluded).
"""

from __future__ import annotations

import gzip
import json
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from vlga.data.bench2drive.rig import B2D_CAMERAS, B2D_LIDAR, CAMERA_FOLDERS, CameraSpec, Mount
from vlga.data.bench2drive.visibility import depth_path

LEAD_CAR_ID, PEDESTRIAN_ID, EGO_ID = 100, 200, 1
LEAD_GAP_M = 10.0
WALL_AHEAD_M = 12.0
CAR_EXTENT = (2.25, 1.0, 0.75)
PEDESTRIAN_EXTENT = (0.3, 0.3, 0.9)


@dataclass(frozen=True)
class SynthRoute:
    """Route parameters; the start pose is arbitrary on purpose so nothing relies on a world-aligned ego."""

    name: str = "SynthScenario/Town01_Route0_Weather0"
    num_frames: int = 36
    frame_rate_hz: float = 10.0
    speed_mps: float = 5.0
    yaw_rate_dps: float = 0.0
    start_xy: tuple[float, float] = (100.0, -50.0)
    start_yaw_deg: float = 30.0
    image_hw: tuple[int, int] = (36, 64)
    #: ``RoadOption`` value of every frame, or one per frame.
    command_near: int | tuple[int, ...] = 4
    pedestrian_accel_mps2: float = 0.0
    #: The control's steer recorded with every frame (CARLA's [-1, 1], positive right), or one per frame.
    steer: float | tuple[float, ...] = 0.0
    #: Roll and pitch rates the IMU's gyroscope reports (CARLA x and y, rad/s); the ground stays flat.
    gyro_roll_pitch_rps: tuple[float, float] = (0.0, 0.0)


def ego_pose(route: SynthRoute, t_s: float) -> tuple[float, float, float]:
    """CARLA world pose of the ego at ``t_s``: x, y (m) and yaw (deg)."""
    yaw0 = math.radians(route.start_yaw_deg)
    rate = math.radians(route.yaw_rate_dps)
    yaw = yaw0 + rate * t_s
    if abs(rate) < 1e-12:
        dx, dy = route.speed_mps * t_s * math.cos(yaw0), route.speed_mps * t_s * math.sin(yaw0)
    else:
        r = route.speed_mps / rate
        dx, dy = r * (math.sin(yaw) - math.sin(yaw0)), r * (math.cos(yaw0) - math.cos(yaw))
    return route.start_xy[0] + dx, route.start_xy[1] + dy, math.degrees(yaw)


def write_synth_route(root: str | Path, route: SynthRoute = SynthRoute()) -> Path:
    """Write the route under ``root / route.name``; returns the route folder."""
    folder = Path(root) / route.name
    depth_folders = [name.replace("rgb_", "depth_") for name in CAMERA_FOLDERS.values()]
    for sub in ["anno", "lidar", *(f"camera/{name}" for name in [*CAMERA_FOLDERS.values(), *depth_folders])]:
        (folder / sub).mkdir(parents=True, exist_ok=True)
    cameras = {cam: CameraSpec(spec.mount, spec.fov_deg, route.image_hw[1], route.image_hw[0])
               for cam, spec in B2D_CAMERAS.items()}
    pedestrian = _ego_offset(route, 0.0, 8.0, 3.0)
    points = _lidar_points()
    for frame in range(route.num_frames):
        t = frame / route.frame_rate_hz
        x, y, yaw = ego_pose(route, t)
        ego_to_world = Mount(x, y, 0.0, yaw).matrix()
        command = route.command_near if isinstance(route.command_near, int) else route.command_near[frame]
        steer = route.steer if isinstance(route.steer, float | int) else route.steer[frame]
        walked = pedestrian + np.array([0.5 * route.pedestrian_accel_mps2 * t ** 2, 0.0, 0.0])
        anno = _anno(route, t, ego_to_world, cameras, walked, command, float(steer))
        with gzip.open(folder / "anno" / f"{frame:05d}.json.gz", "wt", encoding="utf-8") as f:
            json.dump(anno, f)
        np.save(folder / "lidar" / f"{frame:05d}.npy", points.astype(np.float32))
        for i, (cam, spec) in enumerate(cameras.items()):
            image_path = folder / "camera" / CAMERA_FOLDERS[cam] / f"{frame:05d}.jpg"
            cv2.imwrite(str(image_path), _image(spec, i, frame))
            depth = np.full((spec.height, spec.width), 255, dtype=np.uint8)
            cv2.imwrite(str(depth_path(folder, cam, frame)), depth)
    return folder


def _ego_offset(route: SynthRoute, t_s: float, forward_m: float, right_m: float) -> np.ndarray:
    """CARLA world point at (forward, right) of the ego at ``t_s``, on the ground."""
    x, y, yaw = ego_pose(route, t_s)
    c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
    return np.array([x + forward_m * c - right_m * s, y + forward_m * s + right_m * c, 0.0])


def _lidar_points() -> np.ndarray:
    """(N, 3) CARLA ego-frame points: a wall 12 m ahead (|y| <= 3 m, z 0.2..2.6 m), a ground ring at 6 m."""
    ys, zs = np.meshgrid(np.arange(-3.0, 3.01, 0.25), np.arange(0.2, 2.61, 0.2))
    wall = np.stack([np.full(ys.size, WALL_AHEAD_M), ys.ravel(), zs.ravel()], axis=1)
    angle = np.linspace(0.0, 2 * np.pi, 180, endpoint=False)
    ring = np.stack([6.0 * np.cos(angle), 6.0 * np.sin(angle), np.zeros_like(angle)], axis=1)
    return np.concatenate([wall, ring])


def _image(spec: CameraSpec, camera_index: int, frame: int) -> np.ndarray:
    """A small BGR test pattern that differs per camera and frame."""
    h, w = spec.height, spec.width
    gradient = np.linspace(0, 255, w, dtype=np.float32)[None, :].repeat(h, 0)
    img = np.stack([gradient, np.full((h, w), 40.0 * camera_index), np.full((h, w), 5.0 * frame)], axis=-1)
    return np.clip(img, 0, 255).astype(np.uint8)


def _box(kind: str, actor: int, center: np.ndarray, extent: tuple[float, float, float], yaw: float,
         speed: float, extra: dict, ego_xy: tuple[float, float]) -> dict:
    """One ``bounding_boxes`` entry; the actor origin is its box centre, ``distance`` BEV to the ego's."""
    return {"class": kind, "id": str(actor), "center": center.tolist(), "location": center.tolist(),
            "extent": list(extent), "rotation": [0.0, 0.0, yaw], "speed": speed,
            "distance": math.hypot(center[0] - ego_xy[0], center[1] - ego_xy[1]), **extra}


def _anno(route: SynthRoute, t: float, ego_to_world: np.ndarray, cameras: dict[str, CameraSpec],
          pedestrian: np.ndarray, command: int, steer: float) -> dict:
    x, y, yaw = ego_pose(route, t)
    rate = math.radians(route.yaw_rate_dps)
    lidar_to_ego = B2D_LIDAR.matrix()
    sensors = {
        cam: {"intrinsic": spec.intrinsics().tolist(), "cam2ego": spec.mount.matrix().tolist(),
              "world2cam": np.linalg.inv(ego_to_world @ spec.mount.matrix()).tolist(), "fov": spec.fov_deg,
              "image_size_x": spec.width, "image_size_y": spec.height}
        for cam, spec in cameras.items()
    }
    sensors["LIDAR_TOP"] = {"lidar2ego": lidar_to_ego.tolist(),
                            "world2lidar": np.linalg.inv(ego_to_world @ lidar_to_ego).tolist()}
    lead = _ego_offset(route, t, LEAD_GAP_M, 0.0) + np.array([0.0, 0.0, CAR_EXTENT[2]])
    ahead = _ego_offset(route, t, 20.0, 0.0)
    boxes = [
        _box("ego_vehicle", EGO_ID, np.array([x, y, CAR_EXTENT[2]]), CAR_EXTENT, yaw, route.speed_mps,
             {"world2ego": np.linalg.inv(ego_to_world).tolist()}, (x, y)),
        _box("vehicle", LEAD_CAR_ID, lead, CAR_EXTENT, yaw, route.speed_mps, {"base_type": "car"}, (x, y)),
        _box("walker", PEDESTRIAN_ID, pedestrian + np.array([0.0, 0.0, PEDESTRIAN_EXTENT[2]]),
             PEDESTRIAN_EXTENT, 0.0, 0.0, {}, (x, y)),
        _box("traffic_light", 300, ahead, (0.5, 0.5, 2.0), 0.0, 0.0, {}, (x, y)),
    ]
    return {
        "x": x, "y": y, "theta": math.radians(yaw) + math.pi / 2, "speed": route.speed_mps,
        "throttle": 0.5, "steer": steer, "brake": 0.0, "reverse": False,
        "acceleration": [0.0, route.speed_mps * rate, 9.81],
        "angular_velocity": [*route.gyro_roll_pitch_rps, rate],
        "command_near": command, "command_far": command,
        "x_command_near": float(ahead[0]), "y_command_near": float(ahead[1]),
        "x_command_far": float(ahead[0]), "y_command_far": float(ahead[1]),
        "x_target": float(ahead[0]), "y_target": float(ahead[1]), "next_command": command,
        "should_brake": False, "only_ap_brake": False, "weather": {},
        "bounding_boxes": boxes, "sensors": sensors,
    }
