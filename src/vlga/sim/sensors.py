"""An agent's ``sensors()`` rendered from the simulated world, in the leaderboard's ``input_data`` format.

``{id: (frame, data)}`` with CARLA's payloads: cameras BGRA uint8 (H, W, 4); LiDAR float32 (N, 4) x, y, z,
intensity in the sensor's CARLA frame (x forward, y right, z up); GNSS float64 [lat, lon, alt]; IMU float64
[accelerometer xyz (gravity included), gyroscope xyz (rad/s), compass (rad)]; speedometer
``{"speed": m/s}``. GNSS is perturbed as the leaderboard's sensor setup perturbs it (σ
`vlga.conventions.gnss.GNSS_NOISE_STD_DEG` on latitude, longitude and altitude, no bias: about 0.56 m
north-south and 0.41 m east-west at the world's 42 N geo-reference), drawn from a generator seeded per route;
the other sensors are exact, as there. Mounts are CARLA ego-frame offsets from the simulated vehicle's
reference point, its rear axle; the IMU and speedometer report the vehicle's motion on its own axes. Cameras
are drawn by the synthetic data's renderer at the ego's current pose; every sensor reports every tick. Roll and pitch must be 0 (the world is flat).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from vlga.conventions.gnss import GNSS_NOISE_STD_DEG
from vlga.data.bench2drive.frames import STD_CAM_TO_UE_CAM
from vlga.data.bench2drive.rig import CameraSpec, Mount
from vlga.data.geometry import make_pose, yaw_to_quat
from vlga.data.synth.raycast import MISS, raycast
from vlga.data.synth.render import render_camera
from vlga.sim.carla_world import GRAVITY_MPS2, compass_rad, gnss
from vlga.sim.world import SimWorld

CAMERA, LIDAR, GNSS, IMU, SPEEDOMETER = (
    "sensor.camera.rgb", "sensor.lidar.ray_cast", "sensor.other.gnss", "sensor.other.imu", "sensor.speedometer")
SUPPORTED = (CAMERA, LIDAR, GNSS, IMU, SPEEDOMETER)
#: CARLA's defaults for a ray-cast LiDAR.
LIDAR_DEFAULTS = {"channels": 32, "range": 10.0, "upper_fov": 10.0, "lower_fov": -30.0,
                  "points_per_second": 56000, "rotation_frequency": 10.0}
#: CARLA's LiDAR intensity: exp(-attenuation * distance).
LIDAR_ATTENUATION_PER_M = 0.004
#: CARLA's left-handed ego frame (x forward, y right) -> the synthetic ego frame (x forward, y left).
CARLA_TO_EGO = np.diag([1.0, -1.0, 1.0, 1.0])


class SensorSpecError(ValueError):
    """An agent asked for a sensor the simulator cannot provide; the message names it."""


@dataclass(frozen=True)
class SimSensor:
    """One requested sensor: id, type, its spec and the sensor -> synthetic ego transform (4, 4)."""

    id: str
    type: str
    spec: dict[str, Any]
    to_ego: np.ndarray


def _to_ego(spec: dict[str, Any]) -> np.ndarray:
    mount = Mount(float(spec.get("x", 0.0)), float(spec.get("y", 0.0)), float(spec.get("z", 0.0)),
                  float(spec.get("yaw", 0.0)))
    return CARLA_TO_EGO @ mount.matrix()


def parse_sensors(specs: list[dict[str, Any]]) -> list[SimSensor]:
    """Validate an agent's sensor list (unique ids, supported types, no roll or pitch)."""
    out, seen = [], set()
    for i, spec in enumerate(specs):
        kind, sensor_id = spec.get("type"), spec.get("id")
        if kind not in SUPPORTED:
            raise SensorSpecError(f"sensors()[{i}]: type '{kind}' is not simulated (one of {', '.join(SUPPORTED)})")
        if not isinstance(sensor_id, str) or sensor_id in seen:
            raise SensorSpecError(f"sensors()[{i}]: id {sensor_id!r} is missing or not unique")
        if float(spec.get("roll", 0.0)) or float(spec.get("pitch", 0.0)):
            raise SensorSpecError(f"sensors()[{i}] '{sensor_id}': roll and pitch must be 0 in the flat world")
        seen.add(sensor_id)
        out.append(SimSensor(sensor_id, kind, dict(spec), _to_ego(spec)))
    return out


def camera_model(sensor: SimSensor) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """A camera sensor -> (4, 4) camera (x right, y down, z forward) -> ego, (3, 3) K, (H, W)."""
    spec = CameraSpec(Mount(0.0, 0.0, 0.0), float(sensor.spec.get("fov", 90.0)),
                      int(sensor.spec.get("width", 800)), int(sensor.spec.get("height", 600)))
    return sensor.to_ego @ STD_CAM_TO_UE_CAM, spec.intrinsics(), (spec.height, spec.width)


def ego_pose(world: SimWorld) -> np.ndarray:
    """(4, 4) synthetic ego frame -> world, at the ego's current pose."""
    e = world.ego
    return make_pose(yaw_to_quat(e.yaw_rad), [e.x_m, e.y_m, 0.0])


def _lidar_rays(spec: dict[str, Any]) -> np.ndarray:
    """Unit rays (R, 3) of one full sweep in the sensor's CARLA frame (x forward, y right, z up)."""
    p = {**LIDAR_DEFAULTS, **spec}
    channels = int(p["channels"])
    per_channel = max(1, round(float(p["points_per_second"]) / float(p["rotation_frequency"]) / channels))
    elevation = np.radians(np.linspace(float(p["lower_fov"]), float(p["upper_fov"]), channels))
    azimuth = np.linspace(-np.pi, np.pi, per_channel, endpoint=False)
    el, az = np.meshgrid(elevation, azimuth, indexing="ij")
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1).reshape(-1, 3)


class SensorSuite:
    """Renders ``specs`` (an agent's ``sensors()``) from ``world`` every tick; GNSS noise of
    ``gnss_noise_std_deg`` (0: exact fixes) from a generator seeded with ``seed``."""

    def __init__(self, specs: list[dict[str, Any]], gnss_noise_std_deg: float = GNSS_NOISE_STD_DEG,
                 seed: int = 0) -> None:
        if gnss_noise_std_deg < 0.0:
            raise ValueError(f"gnss_noise_std_deg must be >= 0, got {gnss_noise_std_deg}")
        self.sensors = parse_sensors(specs)
        self._rays = {s.id: _lidar_rays(s.spec) for s in self.sensors if s.type == LIDAR}
        self.gnss_noise_std_deg = gnss_noise_std_deg
        self._rng = np.random.default_rng(seed)

    def read(self, world: SimWorld) -> dict[str, tuple[int, Any]]:
        """``input_data`` of the current tick."""
        ego, boxes = ego_pose(world), world.agent_boxes()
        return {s.id: (world.frame, self._payload(s, world, ego, boxes)) for s in self.sensors}

    def read_one(self, sensor: SimSensor, world: SimWorld) -> Any:
        """One sensor's payload now."""
        return self._payload(sensor, world, ego_pose(world), world.agent_boxes())

    def _payload(self, sensor: SimSensor, world: SimWorld, ego: np.ndarray, boxes: tuple) -> Any:
        pose = ego @ sensor.to_ego
        if sensor.type == CAMERA:
            cam_to_ego, k, hw = camera_model(sensor)
            rgb = render_camera(ego @ cam_to_ego, k, hw, world.ground, *boxes, world.categories)
            return np.concatenate([rgb[:, :, ::-1], np.full((*hw, 1), 255, np.uint8)], axis=2)
        if sensor.type == GNSS:
            fix = gnss(pose[:2, 3], float(pose[2, 3]))
            exact = np.array([fix["lat"], fix["lon"], fix["z"]])
            if not self.gnss_noise_std_deg:
                return exact
            return exact + self._rng.normal(0.0, self.gnss_noise_std_deg, 3)
        if sensor.type == IMU:
            e = world.ego
            # CARLA axes: y right, so the leftward lateral acceleration and CCW yaw rate change sign.
            return np.array([e.accel_mps2, -e.lateral_accel_mps2, GRAVITY_MPS2, 0.0, 0.0, -e.yaw_rate_rps,
                             compass_rad(e.yaw_rad)])
        if sensor.type == SPEEDOMETER:
            return {"speed": world.ego.speed_mps}
        return self._lidar(sensor, world, pose, boxes)

    def _lidar(self, sensor: SimSensor, world: SimWorld, pose: np.ndarray, boxes: tuple) -> np.ndarray:
        rays = self._rays[sensor.id]
        max_range = float(sensor.spec.get("range", LIDAR_DEFAULTS["range"]))
        dist, hit = raycast(pose[:3, 3], rays @ pose[:3, :3].T, *boxes, max_range)
        keep = hit != MISS
        points = rays[keep] * dist[keep, None]
        intensity = np.exp(-LIDAR_ATTENUATION_PER_M * dist[keep])
        return np.concatenate([points, intensity[:, None]], axis=1).astype(np.float32)
