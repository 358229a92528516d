"""A hand-built minimal nuScenes-format dataset writer whose poses the tests choose analytically."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from itertools import pairwise
from pathlib import Path

import cv2
import numpy as np

CAMS = ["CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_FRONT_LEFT", "CAM_BACK", "CAM_BACK_LEFT", "CAM_BACK_RIGHT"]
IMAGE_HW = (80, 100)
K = [[100.0, 0.0, 50.0], [0.0, 100.0, 40.0], [0.0, 0.0, 1.0]]
#: What a LiDAR file holds until a test writes its own points: one return 1 km below the sensor, beyond every
#: depth range and box (an empty file is refused as truncated).
PLACEHOLDER_POINT = np.array([[0.0, 0.0, -1000.0]])


def quat_z(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


# Camera looking along ego +x: columns of cam->ego are cam x (ego -y), cam y (ego -z), cam z (ego +x).
# As a matrix [[0, 0, 1], [-1, 0, 0], [0, -1, 0]], i.e. the quaternion (0.5, -0.5, 0.5, -0.5).
FRONT_CAM_QUAT = [0.5, -0.5, 0.5, -0.5]


class MiniDataset:
    """Writes one scene: ego pose(t) given as a function, LiDAR keyframes every 0.5 s and sweeps between."""

    def __init__(
        self,
        root: Path,
        ego: Callable[[float], tuple[float, float, float]],
        num_keyframes: int = 3,
        sweeps_per_keyframe: int = 1,
        camera_delay_s: float = 0.0,
    ) -> None:
        self.root, self.ego = root, ego
        self.rows: dict[str, list[dict]] = {
            t: []
            for t in (
                "scene",
                "sample",
                "sample_data",
                "ego_pose",
                "calibrated_sensor",
                "sensor",
                "sample_annotation",
                "instance",
                "category",
                "log",
                "attribute",
                "visibility",
                "map",
            )
        }
        self.n = 0
        r = self.rows
        r["log"].append(
            {"token": "log0", "logfile": "l", "vehicle": "v", "date_captured": "d", "location": "x"}
        )
        for name in ("vehicle.car", "human.pedestrian.adult", "animal"):
            r["category"].append({"token": f"cat-{name}", "name": name, "description": ""})
        r["sensor"].append({"token": "s-lidar", "channel": "LIDAR_TOP", "modality": "lidar"})
        r["calibrated_sensor"].append(
            {
                "token": "cs-lidar",
                "sensor_token": "s-lidar",
                "translation": [0, 0, 2.0],
                "rotation": quat_z(-math.pi / 2),
                "camera_intrinsic": [],
            }
        )
        for cam in CAMS:
            r["sensor"].append({"token": f"s-{cam}", "channel": cam, "modality": "camera"})
            r["calibrated_sensor"].append(
                {
                    "token": f"cs-{cam}",
                    "sensor_token": f"s-{cam}",
                    "translation": [1.0, 0.0, 1.5],
                    "rotation": FRONT_CAM_QUAT,
                    "camera_intrinsic": K,
                }
            )
        self.samples = []
        for k in range(num_keyframes):
            self.samples.append(
                {
                    "token": f"sample{k}",
                    "timestamp": self.us(0.5 * k),
                    "prev": "",
                    "next": "",
                    "scene_token": "scene0",
                }
            )
        _link(self.samples)
        r["sample"] = self.samples
        r["scene"].append(
            {
                "token": "scene0",
                "name": "scene-0061",
                "log_token": "log0",
                "description": "",
                "nbr_samples": num_keyframes,
                "first_sample_token": "sample0",
                "last_sample_token": f"sample{num_keyframes - 1}",
            }
        )
        lidar = []
        step = 0.5 / (sweeps_per_keyframe + 1)
        for j in range(num_keyframes * (sweeps_per_keyframe + 1) - sweeps_per_keyframe):
            t = j * step
            key = j % (sweeps_per_keyframe + 1) == 0
            k = j // (sweeps_per_keyframe + 1) + (0 if key else 1)
            folder = "samples" if key else "sweeps"
            lidar.append(
                self.sample_data(
                    f"lidar{j}", f"sample{k}", "cs-lidar", t, key, f"{folder}/LIDAR_TOP/{j}.pcd.bin", 0, 0
                )
            )
            self.write_points(lidar[-1], PLACEHOLDER_POINT)
        _link(lidar)
        self.lidar = lidar
        for cam in CAMS:
            rows = []
            for k in range(num_keyframes):
                rows.append(
                    self.sample_data(
                        f"{cam}{k}",
                        f"sample{k}",
                        f"cs-{cam}",
                        0.5 * k + camera_delay_s,
                        True,
                        f"samples/{cam}/{k}.jpg",
                        *IMAGE_HW,
                    )
                )
                (root / rows[-1]["filename"]).parent.mkdir(parents=True, exist_ok=True)
                cv2.imwrite(str(root / rows[-1]["filename"]), np.full(IMAGE_HW + (3,), 128, np.uint8))
            _link(rows)

    @staticmethod
    def us(t: float) -> int:
        return 1_000_000_000 + round(t * 1e6)

    def sample_data(self, token, sample, cs, t, key, filename, h, w) -> dict:
        x, y, yaw = self.ego(t)
        self.rows["ego_pose"].append(
            {
                "token": f"pose-{token}",
                "timestamp": self.us(t),
                "rotation": quat_z(yaw),
                "translation": [x, y, 0.0],
            }
        )
        row = {
            "token": token,
            "sample_token": sample,
            "ego_pose_token": f"pose-{token}",
            "calibrated_sensor_token": cs,
            "timestamp": self.us(t),
            "fileformat": "pcd" if not h else "jpg",
            "is_key_frame": key,
            "height": h,
            "width": w,
            "filename": filename,
            "prev": "",
            "next": "",
        }
        self.rows["sample_data"].append(row)
        return row

    def write_points(self, lidar_row: dict, xyz_lidar: np.ndarray) -> None:
        path = self.root / lidar_row["filename"]
        path.parent.mkdir(parents=True, exist_ok=True)
        pts = np.concatenate([xyz_lidar, np.zeros((len(xyz_lidar), 2))], axis=1).astype(np.float32)
        pts.tofile(path)

    def add_instance(
        self,
        token: str,
        category: str,
        boxes: list[tuple[int, list[float], list[float], float]],
        visibility: str = "4",
    ) -> None:
        """boxes: (keyframe, global centre xyz, size wlh, yaw)."""
        anns = [
            {
                "token": f"{token}-{k}",
                "sample_token": f"sample{k}",
                "instance_token": token,
                "visibility_token": visibility,
                "attribute_tokens": [],
                "translation": c,
                "size": s,
                "rotation": quat_z(yaw),
                "prev": "",
                "next": "",
                "num_lidar_pts": 5,
                "num_radar_pts": 0,
            }
            for k, c, s, yaw in boxes
        ]
        _link(anns)
        self.rows["sample_annotation"] += anns
        self.rows["instance"].append(
            {
                "token": token,
                "category_token": f"cat-{category}",
                "nbr_annotations": len(anns),
                "first_annotation_token": anns[0]["token"],
                "last_annotation_token": anns[-1]["token"],
            }
        )

    def write(self, version: str = "v1.0-mini") -> Path:
        d = self.root / version
        d.mkdir(parents=True, exist_ok=True)
        for name, rows in self.rows.items():
            (d / f"{name}.json").write_text(json.dumps(rows))
        return self.root


def _link(rows: list[dict]) -> None:
    for a, b in pairwise(rows):
        a["next"], b["prev"] = b["token"], a["token"]
