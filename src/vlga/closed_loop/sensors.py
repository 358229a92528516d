"""The agent's sensor suite and the decoding of the leaderboard's ``input_data`` dict.

Cameras are one of ``vlga.closed_loop.rigs.RIGS`` (by default the Bench2Drive dataset rig, 1600 x 900).
GNSS and IMU sit at the rig's LiDAR mount, so a GNSS fix *is* the position of the LiDAR origin that every
trajectory is expressed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

from vlga.closed_loop.rigs import RIGS, Rig
from vlga.conventions.rig import CAMERAS

GNSS_ID, IMU_ID, SPEED_ID = "GPS", "IMU", "SPEED"


def sensor_specs(rig: Rig = RIGS["bench2drive"], cameras: bool = True) -> list[dict[str, Any]]:
    """Leaderboard sensor definitions: the rig's six RGB cameras (unless ``cameras`` is False), IMU (20 Hz),
    GNSS, speedometer (20 Hz)."""
    specs: list[dict[str, Any]] = [
        {"type": "sensor.camera.rgb", "id": cam, "x": spec.mount.x, "y": spec.mount.y, "z": spec.mount.z,
         "roll": 0.0, "pitch": 0.0, "yaw": spec.mount.yaw_deg, "width": spec.width, "height": spec.height,
         "fov": spec.fov_deg}
        for cam, spec in (rig.cameras.items() if cameras else ())
    ]
    at_lidar = {"x": rig.lidar.x, "y": rig.lidar.y, "z": rig.lidar.z, "roll": 0.0, "pitch": 0.0, "yaw": 0.0}
    specs.append({"type": "sensor.other.imu", "id": IMU_ID, "sensor_tick": 0.05, **at_lidar})
    specs.append({"type": "sensor.other.gnss", "id": GNSS_ID, "sensor_tick": 0.01, **at_lidar})
    specs.append({"type": "sensor.speedometer", "id": SPEED_ID, "reading_frequency": 20})
    return specs


@dataclass(frozen=True)
class SensorFrame:
    """One tick of decoded sensors.

    ``images`` (V, 3, H, W) uint8 RGB in vlga camera order (V = 6, or 0 for an agent without cameras); ``lat``/``lon`` degrees; ``compass`` rad (NaN when
    the IMU had none); ``accel`` (3,) m/s^2 and ``gyro`` (3,) rad/s in the CARLA ego frame; ``speed`` m/s.
    """

    images: np.ndarray
    lat: float
    lon: float
    compass: float
    accel: np.ndarray
    gyro: np.ndarray
    speed: float


def _payload(input_data: dict[str, Any], key: str) -> Any:
    try:
        return input_data[key][1]
    except (KeyError, IndexError, TypeError):
        raise ValueError(f"input_data: missing sensor '{key}' (expected (frame, data) tuples)") from None


def camera_image(bgra: np.ndarray, image_hw: tuple[int, int], jpeg_quality: int) -> np.ndarray:
    """CARLA BGRA (H, W, 4) -> (3, H', W') uint8 RGB at ``image_hw``.

    The dataset's JPEGs were saved at quality 20; re-encoding at the same quality (0 disables) keeps the
    artefacts the model was trained on.
    """
    bgr = np.ascontiguousarray(np.asarray(bgra)[:, :, :3])
    if jpeg_quality > 0:
        ok, buf = cv2.imencode(".jpg", bgr, [int(cv2.IMWRITE_JPEG_QUALITY), int(jpeg_quality)])
        if not ok:
            raise ValueError("camera frame could not be JPEG-encoded")
        bgr = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    if bgr.shape[:2] != tuple(image_hw):
        bgr = cv2.resize(bgr, (image_hw[1], image_hw[0]), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(bgr[:, :, ::-1].transpose(2, 0, 1))


def read_sensors(input_data: dict[str, Any], image_hw: tuple[int, int], jpeg_quality: int,
                 cameras: Sequence[str] = CAMERAS) -> SensorFrame:
    """Decode the leaderboard's ``{id: (frame, data)}`` dict; ``images`` holds ``cameras`` in that order."""
    images = np.stack([camera_image(_payload(input_data, cam), image_hw, jpeg_quality) for cam in cameras]
                      ) if cameras else np.zeros((0, 3, *image_hw), dtype=np.uint8)
    gnss = np.asarray(_payload(input_data, GNSS_ID), dtype=np.float64)
    imu = np.asarray(_payload(input_data, IMU_ID), dtype=np.float64)
    if gnss.shape[0] < 2 or imu.shape != (7,):
        raise ValueError(f"input_data: GPS must hold (lat, lon, alt) and IMU 7 values, got {gnss.shape}, "
                         f"{imu.shape}")
    speed = _payload(input_data, SPEED_ID)
    speed = float(speed["speed"]) if isinstance(speed, dict) else float(speed)
    compass = float(imu[6])
    # The simulator sometimes reports NaN IMU readings for a few ticks; zero motion is the safe reading.
    accel, gyro = (np.zeros(3), np.zeros(3)) if math.isnan(compass) else (imu[:3], imu[3:6])
    return SensorFrame(images, float(gnss[0]), float(gnss[1]), compass, np.nan_to_num(accel),
                       np.nan_to_num(gyro), 0.0 if math.isnan(speed) else speed)
