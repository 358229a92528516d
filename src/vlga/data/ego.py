"""nuScenes ego targets in the current LIDAR_TOP frame: past/future waypoints and ego status."""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from vlga.conventions.rig import LIDAR
from vlga.data.errors import DataError
from vlga.data.geometry import invert_pose, transform_points, wrap_angle, yaw_of
from vlga.data.source import EgoStatus
from vlga.data.tables import NuScenesTables, Record


def neighbour_samples(
    tables: NuScenesTables, sample: Record, steps: int, direction: str
) -> list[Record | None]:
    """The ``steps`` keyframes after (``next``) or before (``prev``) ``sample``, nearest first; None past the end."""
    out: list[Record | None] = []
    token = sample[direction]
    for _ in range(steps):
        if not token:
            out.append(None)
            continue
        record = tables.get("sample", token)
        out.append(record)
        token = record[direction]
    return out


def waypoints(
    tables: NuScenesTables, samples: list[Record | None], global_to_lidar: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """LIDAR_TOP origins of ``samples`` in the current LIDAR_TOP frame -> (T, 2) metres and (T,) validity."""
    traj = np.zeros((len(samples), 2), dtype=np.float32)
    mask = np.zeros(len(samples), dtype=bool)
    for i, sample in enumerate(samples):
        if sample is None:
            continue
        origin = tables.frame(tables.keyframe_data(sample, LIDAR)).sensor_to_global[:3, 3]
        traj[i] = transform_points(global_to_lidar, origin[None])[0, :2]
        mask[i] = True
    return traj, mask


def ego_status(tables: NuScenesTables, sample: Record, scene: Record) -> EgoStatus:
    """Ego status at ``sample``: from ``can_bus/<scene>_pose.json`` when present, else from ego poses."""
    lidar_sd = tables.keyframe_data(sample, LIDAR)
    ego_to_lidar_rot = tables.frame(lidar_sd).sensor_to_ego[:3, :3].T
    can_path = tables.root / "can_bus" / f"{scene['name']}_pose.json"
    if can_path.exists():
        return _status_from_can(can_path, sample["timestamp"], ego_to_lidar_rot)
    return _status_from_poses(tables, lidar_sd)


@lru_cache(maxsize=4)
def _load_can_pose(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """A scene's CAN-bus pose messages -> (N,) utime and (N, 9) vel | accel | rotation_rate (ego frame).

    Cached: the ~40 keyframes of a scene read the same file, usually one after the other.
    """
    try:
        messages = json.loads(path.read_text())
        utime = np.array([m["utime"] for m in messages], dtype=np.int64)
        values = np.array([[*m["vel"], *m["accel"], *m["rotation_rate"]] for m in messages], dtype=np.float64)
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise DataError(f"{path}: unreadable CAN-bus pose messages ({exc!r})") from None
    if values.ndim != 2 or values.shape[1] != 9 or len(utime) == 0:
        raise DataError(f"{path}: CAN-bus pose messages need 3-vectors vel, accel, rotation_rate")
    return utime, values


def _status_from_can(path: Path, timestamp_us: int, ego_to_lidar_rot: np.ndarray) -> EgoStatus:
    utime, values = _load_can_pose(path)
    vel, acc, rate = np.split(values[int(np.argmin(np.abs(utime - timestamp_us)))], 3)
    return EgoStatus(
        (ego_to_lidar_rot @ vel)[:2].astype(np.float32),
        (ego_to_lidar_rot @ acc)[:2].astype(np.float32),
        float(rate[2]),
    )


def _status_from_poses(tables: NuScenesTables, lidar_sd: Record) -> EgoStatus:
    """Finite differences of ego poses over the neighbouring LiDAR readings (sweeps, 20 Hz on nuScenes)."""
    current = tables.frame(lidar_sd)
    chain = [
        tables.get("sample_data", lidar_sd["prev"]) if lidar_sd["prev"] else None,
        lidar_sd,
        tables.get("sample_data", lidar_sd["next"]) if lidar_sd["next"] else None,
    ]
    frames = [tables.frame(sd) for sd in chain if sd is not None]
    global_to_lidar_rot = invert_pose(current.sensor_to_global)[:3, :3]
    if len(frames) < 2:
        return EgoStatus(np.zeros(2, np.float32), np.zeros(2, np.float32), 0.0)
    pos = np.stack([f.ego_to_global[:3, 3] for f in frames])
    yaw = np.array([yaw_of(f.ego_to_global[:3, :3]) for f in frames])
    t = np.array([f.time_s for f in frames])
    vel_global = (pos[-1] - pos[0]) / (t[-1] - t[0])
    yaw_rate = float(wrap_angle(yaw[-1] - yaw[0]) / (t[-1] - t[0]))
    accel_global = np.zeros(3)
    if len(frames) == 3:
        v_before = (pos[1] - pos[0]) / (t[1] - t[0])
        v_after = (pos[2] - pos[1]) / (t[2] - t[1])
        accel_global = (v_after - v_before) / (0.5 * (t[2] - t[0]))
    return EgoStatus(
        (global_to_lidar_rot @ vel_global)[:2].astype(np.float32),
        (global_to_lidar_rot @ accel_global)[:2].astype(np.float32),
        yaw_rate,
    )
