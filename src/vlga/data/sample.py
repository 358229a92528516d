"""The one sample builder: what a source reads for a sample -> the prepared sample (targets, pointmaps)."""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from vlga.config import ConfigError
from vlga.conventions.depth import DEPTH_RANGE_M
from vlga.conventions.horizon import NUM_FUTURE_STEPS, NUM_PAST_STEPS
from vlga.data.classes import CATEGORY_TO_DETECTION
from vlga.data.geometry import invert_pose
from vlga.data.images import scale_intrinsics
from vlga.data.pointmap import project_pointmap
from vlga.data.source import CameraView, SampleSource
from vlga.data.targets import agent_targets, collision_occupancy, driving_command


@dataclass(frozen=True)
class SampleConfig:
    """What a prepared nuScenes-format sample contains; changing any field changes the prepared files."""

    image_hw: tuple[int, int] = (96, 192)
    num_sweeps: int = 10
    depth_range_m: tuple[float, float] = DEPTH_RANGE_M
    fut_steps: int = NUM_FUTURE_STEPS
    past_steps: int = NUM_PAST_STEPS
    #: mmdet3d's ``valid_flag``: a box needs this many LiDAR + radar returns to be a target.
    min_box_points: int = 1
    #: nuScenes categories outside the detection classes (e.g. ``movable_object.debris``) whose boxes the
    #: planning collision check counts besides UniAD's vehicle occupancy: written as ``collision_occupancy``,
    #: never into P's targets (boxes, labels, ``occupancy``). Empty (the default): UniAD's protocol, no key.
    collision_categories: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "collision_categories", tuple(self.collision_categories))
        annotated = [c for c in self.collision_categories if c in CATEGORY_TO_DETECTION]
        if annotated:
            raise ConfigError(f"data.collision_categories: '{annotated[0]}' is a detection class's category "
                              f"(P's targets hold it); name categories outside CATEGORY_TO_DETECTION")

    def to_json(self) -> str:
        fields = {k: list(v) if isinstance(v, tuple) else v for k, v in self.__dict__.items()}
        # Left out while empty, so every set prepared before the option existed keeps its config.
        if not self.collision_categories:
            del fields["collision_categories"]
        return json.dumps(fields, sort_keys=True)


@dataclass(frozen=True)
class PreparedSample:
    """Numeric arrays (keys in docs/batch_format.md, pointmaps sparse) and string metadata (None where unknown)."""

    arrays: dict[str, np.ndarray]
    meta: dict[str, str | None]


class SampleBuilder:
    """Sample tokens of one source -> PreparedSample objects at ``image_hw`` (H, W).

    Every source goes through here, so camera geometry, pointmaps, agents now and future, occupancy, ego
    targets and the command are computed one way whatever the dataset.
    """

    def __init__(
        self,
        source: SampleSource,
        image_hw: tuple[int, int],
        depth_range_m: tuple[float, float] = DEPTH_RANGE_M,
    ) -> None:
        self.source = source
        self.image_hw = (int(image_hw[0]), int(image_hw[1]))
        self.depth_range_m = depth_range_m

    def build(self, sample_token: str) -> PreparedSample:
        raw = self.source.read(sample_token)
        arrays = self._cameras(raw.cameras, raw.points_lidar)
        arrays["ego_fut_traj"], arrays["ego_fut_mask"] = raw.ego_future
        arrays["ego_past_traj"], arrays["ego_past_mask"] = raw.ego_past
        arrays["ego_velocity"], arrays["ego_accel"] = raw.ego_status.velocity, raw.ego_status.accel
        arrays["ego_yaw_rate"] = np.array(raw.ego_status.yaw_rate, dtype=np.float32)
        command = driving_command(*raw.ego_future) if raw.command is None else raw.command
        arrays["command"] = np.array(command, dtype=np.int64)
        arrays.update(agent_targets(raw.agents, raw.future_agents))
        if raw.future_obstacles is not None:
            arrays["collision_occupancy"] = collision_occupancy(arrays["occupancy"], raw.future_obstacles)
        arrays.update(raw.extras)
        meta = {
            "sample_token": raw.sample_token,
            "scene_token": raw.scene_token,
            "image_files": json.dumps([view.image_file for view in raw.cameras]),
            "image_native_hw": json.dumps([[int(h), int(w)] for h, w in (v.native_hw for v in raw.cameras)]),
            "scene_description": raw.scene_description,
        }
        return PreparedSample(arrays, meta)

    def _cameras(self, cameras: list[CameraView], points_lidar: np.ndarray) -> dict[str, np.ndarray]:
        """Intrinsics at the training size, camera -> LIDAR, and each camera's sparse GT pointmap."""
        intrinsics, index, xyz, offsets = [], [], [], [0]
        for view in cameras:
            k = scale_intrinsics(view.k_native, view.native_hw, self.image_hw)
            sparse = project_pointmap(
                points_lidar, invert_pose(view.cam_to_lidar), k, self.image_hw, self.depth_range_m
            )
            intrinsics.append(k)
            index.append(sparse.flat_index)
            xyz.append(sparse.xyz_lidar)
            offsets.append(offsets[-1] + len(sparse.flat_index))
        return {
            "intrinsics": np.stack(intrinsics).astype(np.float32),
            "cam_to_lidar": np.stack([view.cam_to_lidar for view in cameras]).astype(np.float32),
            "pointmap_index": np.concatenate(index).astype(np.int32),
            "pointmap_xyz": np.concatenate(xyz).astype(np.float32),
            "pointmap_offsets": np.array(offsets, dtype=np.int64),
        }
