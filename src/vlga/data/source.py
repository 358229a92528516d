"""What a source adapter (nuScenes tables, Bench2Drive annotations) reads for one sample, before any target.

Everything is in the sample's current LIDAR frame (`vlga.conventions.rig.LIDAR`: x right, y forward, z up, m).
`vlga.data.sample.SampleBuilder` turns a `SourceSample` into the prepared sample, one way for every source.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

#: Box layout of every source: x, y, z (centre), w, l, h, yaw (of the length axis, from +x, CCW), vx, vy.
BOX_DIM = 9


@dataclass(frozen=True)
class CameraView:
    """One camera: (3, 3) K at ``native_hw`` (H, W), (4, 4) camera -> current LIDAR, image path under root."""

    k_native: np.ndarray
    native_hw: tuple[int, int]
    cam_to_lidar: np.ndarray
    image_file: str


@dataclass(frozen=True)
class Agents:
    """One frame's agents: (M, 9) float32 boxes, (M,) int64 class index and instance id, (M,) bool visible.

    Instance ids are unique within a scene and the same for an agent in every frame; ``visible`` marks the
    agents visible enough to count in the occupancy.
    """

    boxes: np.ndarray
    labels: np.ndarray
    ids: np.ndarray
    visible: np.ndarray


@dataclass(frozen=True)
class EgoStatus:
    """Ego velocity (m/s) and acceleration (m/s^2) on LIDAR axes (2,), yaw rate (rad/s, CCW)."""

    velocity: np.ndarray
    accel: np.ndarray
    yaw_rate: float


@dataclass(frozen=True)
class SourceSample:
    """One sample as its source reads it.

    ``cameras`` in `vlga.conventions.rig.CAMERAS` order; ``points_lidar`` (N, 3) the LiDAR points the
    pointmaps are projected from; ``ego_future``/``ego_past`` (T, 2) float32 waypoints and (T,) bool validity,
    past oldest first; ``future_agents`` the agents at each future keyframe, None where the recording has
    ended; ``future_obstacles``, where the planning collision check also counts boxes P has no target for
    (`vlga.data.sample.SampleConfig.collision_categories`), their (K, 9) boxes at each future keyframe (None
    where the recording has ended), else None; ``scene_description`` the scene's free-text description where the format has one (nuScenes'
    ``scene.description``; the embedded set's is ``"synthetic KIND"``, its scenario kind); ``command`` the driving command (`vlga.conventions.horizon` codes) where the source records the
    one the policy is given when driving (Bench2Drive's route command), None to derive it from
    ``ego_future`` (nuScenes, `vlga.data.targets.driving_command`); ``extras`` further source-specific
    arrays passed through to the batch.
    """

    sample_token: str
    scene_token: str
    cameras: list[CameraView]
    points_lidar: np.ndarray
    ego_future: tuple[np.ndarray, np.ndarray]
    ego_past: tuple[np.ndarray, np.ndarray]
    ego_status: EgoStatus
    agents: Agents
    future_agents: list[Agents | None]
    command: int | None = None
    future_obstacles: list[np.ndarray | None] | None = None
    scene_description: str | None = None
    extras: dict[str, np.ndarray] = field(default_factory=dict)


class SampleSource(Protocol):
    """A dataset format, read sample by sample; ``root`` is where the image files are."""

    root: Path

    def read(self, sample_token: str) -> SourceSample:
        """Everything the builder needs for one sample."""
        ...
