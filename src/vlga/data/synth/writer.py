"""Writes a synthetic world as a valid nuScenes-format dataset (v1.0-mini-like tables, JPEGs, .pcd.bin).

Splits: the scenes are named ``synth-NNNN``; the last ``val_scenes`` form ``val``, the rest ``train``,
recorded in the extra ``splits.json`` table that :class:`vlga.data.tables.NuScenesTables` honours.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

import cv2
import numpy as np

from vlga.config import ConfigError, from_dict
from vlga.conventions.rig import LIDAR
from vlga.data.geometry import make_pose, rot_to_quat, transform_points, yaw_to_quat
from vlga.data.lidar import write_lidar_points
from vlga.data.synth.lidar import SynthLidar
from vlga.data.synth.raycast import points_in_boxes
from vlga.data.synth.render import render_camera, road_polygons
from vlga.data.synth.rig import cameras, lidar_to_ego
from vlga.data.synth.world import ALL_KINDS, KIND_REVISIONS, KINDS, Scenario, make_scenario

GENERATOR_VERSION = 1
VERSION = "v1.0-mini"
KEYFRAME_PERIOD_S = 0.5
LIDAR_PERIOD_S = 0.1
ANNOTATION_RANGE_M = 60.0
_TIME_BASE_US = 1_533_000_000_000_000

CATEGORIES = (
    "animal",
    "human.pedestrian.adult",
    "human.pedestrian.child",
    "human.pedestrian.construction_worker",
    "human.pedestrian.personal_mobility",
    "human.pedestrian.police_officer",
    "human.pedestrian.stroller",
    "human.pedestrian.wheelchair",
    "movable_object.barrier",
    "movable_object.debris",
    "movable_object.pushable_pullable",
    "movable_object.trafficcone",
    "static_object.bicycle_rack",
    "vehicle.bicycle",
    "vehicle.bus.bendy",
    "vehicle.bus.rigid",
    "vehicle.car",
    "vehicle.construction",
    "vehicle.emergency.ambulance",
    "vehicle.emergency.police",
    "vehicle.motorcycle",
    "vehicle.trailer",
    "vehicle.truck",
)
ATTRIBUTES = (
    "vehicle.moving",
    "vehicle.stopped",
    "vehicle.parked",
    "pedestrian.moving",
    "pedestrian.standing",
)
VISIBILITY_LEVELS = {"1": "v0-40", "2": "v40-60", "3": "v60-80", "4": "v80-100"}


@dataclass(frozen=True)
class SynthConfig:
    """Size and world of the generated set (YAML: ``data.synth``); every field feeds the cache key."""

    #: The demo set: 21 train scenes (each kind four times or more) and the last 2 for val (stop and
    #: curve_right). With 6 train scenes the tiny policy did not generalise to the val scenes (issue #14).
    num_scenes: int = 23
    keyframes_per_scene: int = 20
    seed: int = 0
    image_hw: tuple[int, int] = (224, 400)
    val_scenes: int = 2
    lidar_beams: int = 16
    lidar_azimuths: int = 300
    lidar_range_m: float = 70.0
    #: LiDAR sweeps recorded before the first keyframe, so early keyframes have a sweep history too.
    pre_sweeps: int = 10
    #: Scenario kinds scene i cycles through (kind ``(i + seed) % len(kinds)``); world.ALL_KINDS has all nine.
    kinds: tuple[str, ...] = KINDS
    #: Factor range scaling the stop / nudge / stop_or_go obstacle car; None: every car has the fixed size.
    obstacle_scale: tuple[float, float] | None = None
    #: Random obstacle distance, stop gap (1-5 m bumper to rear), truck and kerb car sizes and kerb offsets.
    random_layout: bool = False

    def __post_init__(self) -> None:
        # YAML and argparse give lists; equality and the cache key want the tuples the defaults are.
        object.__setattr__(self, "image_hw", tuple(int(v) for v in self.image_hw))
        if isinstance(self.kinds, str):
            raise ConfigError(f"kinds: expected a list of kinds, got '{self.kinds}'")
        object.__setattr__(self, "kinds", tuple(self.kinds))
        unknown = [k for k in self.kinds if k not in ALL_KINDS]
        if unknown or not self.kinds:
            raise ConfigError(f"kinds: unknown kind '{unknown[0]}' (kinds: {', '.join(ALL_KINDS)})" if unknown
                              else "kinds: empty; name at least one of " + ", ".join(ALL_KINDS))
        if self.obstacle_scale is not None:
            try:
                scale = tuple(float(v) for v in self.obstacle_scale)
            except (TypeError, ValueError):
                scale = ()
            if len(scale) != 2 or not 0 < scale[0] <= scale[1]:
                raise ConfigError(f"obstacle_scale: expected [low, high] with 0 < low <= high, "
                                  f"got {self.obstacle_scale!r}")
            object.__setattr__(self, "obstacle_scale", scale)

    def key(self) -> str:
        blob = json.dumps(self.__dict__, sort_keys=True, default=list)
        revised = {kind: KIND_REVISIONS[kind] for kind in self.kinds if kind in KIND_REVISIONS}
        if revised:  # only sets of a revised kind change their key
            blob += json.dumps(revised, sort_keys=True)
        return (
            f"synth-g{GENERATOR_VERSION}-s{self.seed}-n{self.num_scenes}x{self.keyframes_per_scene}-"
            f"{self.image_hw[1]}x{self.image_hw[0]}-{hashlib.sha256(blob.encode()).hexdigest()[:8]}"
        )


def synth_config(fields: dict | None) -> SynthConfig:
    """``data.synth`` (SynthConfig fields; None: the default demo set) -> SynthConfig; a bad key or value fails
    in one line naming it."""
    try:
        return from_dict(SynthConfig, fields, "data.synth")
    except ConfigError as exc:
        message = str(exc)
        raise ConfigError(message if message.startswith("data.synth") else f"data.synth.{message}") from None


class _Tables:
    """Accumulates table rows; tokens are deterministic hashes of (seed, name)."""

    def __init__(self, seed: int) -> None:
        self.seed = seed
        self.rows: dict[str, list[dict]] = {}

    def token(self, *parts: object) -> str:
        return hashlib.md5("/".join(map(str, (self.seed, *parts))).encode()).hexdigest()

    def add(self, table: str, row: dict) -> dict:
        self.rows.setdefault(table, []).append(row)
        return row


def _timestamp(scene_index: int, t_s: float) -> int:
    return _TIME_BASE_US + scene_index * 100_000_000 + 2_000_000 + round(t_s * 1e6)


def pose_matrix(xy: np.ndarray, yaw: float) -> np.ndarray:
    """Ego xy (2,) m and yaw rad -> (4, 4) ego -> world on the ground plane (z = 0)."""
    return make_pose(yaw_to_quat(yaw), [xy[0], xy[1], 0.0])


def _link(rows: list[dict]) -> None:
    for a, b in pairwise(rows):
        a["next"], b["prev"] = b["token"], a["token"]


def generate(out_dir: str | Path, config: SynthConfig | None = None) -> Path:
    """Write the dataset into ``out_dir`` (created; must not hold a dataset already) -> ``out_dir``."""
    config = config or SynthConfig()
    out = Path(out_dir)
    if (out / VERSION).exists():
        raise FileExistsError(f"{out / VERSION}: a dataset is already there; choose another --out")
    tables = _Tables(config.seed)
    for cat in CATEGORIES:
        tables.add("category", {"token": tables.token("category", cat), "name": cat, "description": cat})
    for attr in ATTRIBUTES:
        tables.add("attribute", {"token": tables.token("attribute", attr), "name": attr, "description": attr})
    for tok, level in VISIBILITY_LEVELS.items():
        tables.add("visibility", {"token": tok, "level": level, "description": f"visibility {level}"})
    channels = [LIDAR] + [c.channel for c in cameras(config.image_hw)]
    for ch in channels:
        tables.add(
            "sensor",
            {
                "token": tables.token("sensor", ch),
                "channel": ch,
                "modality": "lidar" if ch == LIDAR else "camera",
            },
        )
    n_train = config.num_scenes - config.val_scenes
    for i in range(config.num_scenes):
        _write_scene(out, tables, config, i)
    names = [f"synth-{i:04d}" for i in range(config.num_scenes)]
    tables.rows["splits"] = {"train": names[:n_train], "val": names[n_train:]}  # type: ignore[assignment]
    version_dir = out / VERSION
    version_dir.mkdir(parents=True, exist_ok=True)
    for name, rows in tables.rows.items():
        (version_dir / f"{name}.json").write_text(json.dumps(rows, indent=0))
    return out


def scene_scenario(config: SynthConfig, index: int) -> Scenario:
    """The world of scene ``index`` of the set ``config`` describes (its kind cycles with index and seed)."""
    rng = np.random.default_rng([config.seed, index])
    kind = config.kinds[(index + config.seed) % len(config.kinds)]
    return make_scenario(kind, rng, (config.keyframes_per_scene - 1) * KEYFRAME_PERIOD_S, config.obstacle_scale,
                         config.random_layout)


def _write_scene(out: Path, tables: _Tables, config: SynthConfig, index: int) -> None:
    scenario = scene_scenario(config, index)
    name = f"synth-{index:04d}"
    log_token, map_token = tables.token(name, "log"), tables.token(name, "map")
    tables.add(
        "log",
        {
            "token": log_token,
            "logfile": name,
            "vehicle": "synth",
            "date_captured": "2018-08-01",
            "location": "synth-town",
        },
    )
    map_file = f"maps/{map_token}.png"
    (out / "maps").mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out / map_file), np.zeros((8, 8), np.uint8))
    tables.add(
        "map",
        {"token": map_token, "log_tokens": [log_token], "category": "semantic_prior", "filename": map_file},
    )
    calib = {}
    lidar_pose = lidar_to_ego()
    calib[LIDAR] = tables.add(
        "calibrated_sensor",
        {
            "token": tables.token(name, "calib", LIDAR),
            "sensor_token": tables.token("sensor", LIDAR),
            "translation": lidar_pose[:3, 3].tolist(),
            "rotation": rot_to_quat(lidar_pose[:3, :3]).tolist(),
            "camera_intrinsic": [],
        },
    )
    cams = cameras(config.image_hw)
    for cam in cams:
        calib[cam.channel] = tables.add(
            "calibrated_sensor",
            {
                "token": tables.token(name, "calib", cam.channel),
                "sensor_token": tables.token("sensor", cam.channel),
                "translation": cam.cam_to_ego[:3, 3].tolist(),
                "rotation": rot_to_quat(cam.cam_to_ego[:3, :3]).tolist(),
                "camera_intrinsic": cam.k.tolist(),
            },
        )
    samples = []
    for k in range(config.keyframes_per_scene):
        t = k * KEYFRAME_PERIOD_S
        samples.append(
            tables.add(
                "sample",
                {
                    "token": tables.token(name, "sample", k),
                    "timestamp": _timestamp(index, t),
                    "scene_token": tables.token(name),
                    "prev": "",
                    "next": "",
                },
            )
        )
    _link(samples)
    tables.add(
        "scene",
        {
            "token": tables.token(name),
            "log_token": log_token,
            "nbr_samples": len(samples),
            "first_sample_token": samples[0]["token"],
            "last_sample_token": samples[-1]["token"],
            "name": name,
            "description": f"synthetic {scenario.kind}",
        },
    )

    def ego_pose(t_s: float, label: str) -> tuple[dict, np.ndarray]:
        xy, yaw = scenario.ego_pose(np.array([t_s]))
        pose = pose_matrix(xy[0], float(yaw[0]))
        row = tables.add(
            "ego_pose",
            {
                "token": tables.token(name, "ego_pose", label),
                "timestamp": _timestamp(index, t_s),
                "rotation": rot_to_quat(pose[:3, :3]).tolist(),
                "translation": pose[:3, 3].tolist(),
            },
        )
        return row, pose

    keyframe_points = _write_lidar(
        out, tables, config, scenario, name, index, samples, calib[LIDAR], ego_pose
    )
    ground = road_polygons(scenario.road)
    categories = [a.category for a in scenario.agents]
    for cam in cams:
        rows = []
        for k, sample in enumerate(samples):
            t = k * KEYFRAME_PERIOD_S + cam.time_offset_s
            pose_row, ego = ego_pose(t, f"{cam.channel}/{k}")
            centres, sizes, yaws = scenario.agent_boxes(t)
            rgb = render_camera(
                ego @ cam.cam_to_ego, cam.k, config.image_hw, ground, centres, sizes, yaws, categories
            )
            ts = _timestamp(index, t)
            filename = f"samples/{cam.channel}/{name}__{cam.channel}__{ts}.jpg"
            (out / filename).parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(
                str(out / filename), np.ascontiguousarray(rgb[:, :, ::-1]), [cv2.IMWRITE_JPEG_QUALITY, 90]
            )
            rows.append(
                tables.add(
                    "sample_data",
                    _sample_data(
                        tables.token(name, cam.channel, k),
                        sample["token"],
                        pose_row["token"],
                        calib[cam.channel]["token"],
                        ts,
                        True,
                        filename,
                        "jpg",
                        config.image_hw,
                    ),
                )
            )
        _link(rows)
    _write_annotations(tables, scenario, name, samples, keyframe_points)


def _sample_data(
    token: str,
    sample_token: str,
    pose_token: str,
    calib_token: str,
    ts: int,
    key: bool,
    filename: str,
    fileformat: str,
    hw: tuple[int, int],
) -> dict:
    return {
        "token": token,
        "sample_token": sample_token,
        "ego_pose_token": pose_token,
        "calibrated_sensor_token": calib_token,
        "timestamp": ts,
        "fileformat": fileformat,
        "is_key_frame": key,
        "height": hw[0],
        "width": hw[1],
        "filename": filename,
        "prev": "",
        "next": "",
    }


def _write_lidar(
    out: Path,
    tables: _Tables,
    config: SynthConfig,
    scenario: Scenario,
    name: str,
    index: int,
    samples: list[dict],
    calib: dict,
    ego_pose,
) -> list[np.ndarray]:
    """All LiDAR readings at 10 Hz -> sample_data rows; returns each keyframe's points in the world frame."""
    lidar = SynthLidar(config.lidar_beams, config.lidar_azimuths, config.lidar_range_m)
    per_key = round(KEYFRAME_PERIOD_S / LIDAR_PERIOD_S)
    rows, keyframe_points = [], []
    for j in range(-config.pre_sweeps, (len(samples) - 1) * per_key + 1):
        t = j * LIDAR_PERIOD_S
        is_key = j >= 0 and j % per_key == 0
        pose_row, ego = ego_pose(t, f"{LIDAR}/{j}")
        sweep = lidar.sweep(scenario, t, ego)
        ts = _timestamp(index, t)
        folder = "samples" if is_key else "sweeps"
        filename = f"{folder}/{LIDAR}/{name}__{LIDAR}__{ts}.pcd.bin"
        (out / filename).parent.mkdir(parents=True, exist_ok=True)
        write_lidar_points(out / filename, sweep.pcd())
        sample_token = (
            samples[j // per_key]["token"] if is_key else samples[max(0, -(-j // per_key))]["token"]
        )
        rows.append(
            tables.add(
                "sample_data",
                _sample_data(
                    tables.token(name, LIDAR, j),
                    sample_token,
                    pose_row["token"],
                    calib["token"],
                    ts,
                    is_key,
                    filename,
                    "pcd",
                    (0, 0),
                ),
            )
        )
        if is_key:
            keyframe_points.append(transform_points(sweep.sensor_to_world, sweep.xyz))
    _link(rows)
    return keyframe_points


def _write_annotations(
    tables: _Tables, scenario: Scenario, name: str, samples: list[dict], keyframe_points: list[np.ndarray]
) -> None:
    chains: dict[str, list[dict]] = {}
    cat_token = {row["name"]: row["token"] for row in tables.rows["category"]}
    attr_token = {row["name"]: row["token"] for row in tables.rows["attribute"]}
    for k, sample in enumerate(samples):
        t = k * KEYFRAME_PERIOD_S
        centres, sizes, yaws = scenario.agent_boxes(t)
        ego_xy, _ = scenario.ego_pose(np.array([t]))
        counts = points_in_boxes(keyframe_points[k], centres, sizes, yaws)
        for a, agent in enumerate(scenario.agents):
            if np.linalg.norm(centres[a, :2] - ego_xy[0]) > ANNOTATION_RANGE_M:
                continue
            # Visibility from LiDAR coverage: a stand-in for nuScenes' camera-based visibility levels.
            visibility = "1" if counts[a] == 0 else "2" if counts[a] < 10 else "3" if counts[a] < 30 else "4"
            if agent.category.startswith("vehicle"):
                attr = "vehicle.moving" if agent.speed_mps > 0 else "vehicle.parked"
            elif agent.category.startswith("human"):
                attr = "pedestrian.moving" if agent.speed_mps > 0 else "pedestrian.standing"
            else:
                attr = None
            row = tables.add(
                "sample_annotation",
                {
                    "token": tables.token(name, "ann", agent.name, k),
                    "sample_token": sample["token"],
                    "instance_token": tables.token(name, "instance", agent.name),
                    "visibility_token": visibility,
                    "attribute_tokens": [attr_token[attr]] if attr else [],
                    "translation": centres[a].tolist(),
                    "size": sizes[a].tolist(),
                    "rotation": yaw_to_quat(yaws[a]).tolist(),
                    "prev": "",
                    "next": "",
                    "num_lidar_pts": int(counts[a]),
                    "num_radar_pts": 0,
                },
            )
            chains.setdefault(agent.name, []).append(row)
    categories = {a.name: a.category for a in scenario.agents}
    for agent_name, rows in chains.items():
        _link(rows)
        tables.add(
            "instance",
            {
                "token": tables.token(name, "instance", agent_name),
                "category_token": cat_token[categories[agent_name]],
                "nbr_annotations": len(rows),
                "first_annotation_token": rows[0]["token"],
                "last_annotation_token": rows[-1]["token"],
            },
        )
