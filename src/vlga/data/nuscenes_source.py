"""Source adapter for nuScenes-format tables (real nuScenes and the embedded synthetic set)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vlga.conventions.rig import CAMERAS, LIDAR
from vlga.data.agents import boxes_in_frame, detection_annotations, obstacle_boxes
from vlga.data.ego import ego_status, neighbour_samples, waypoints
from vlga.data.errors import DataError
from vlga.data.geometry import invert_pose
from vlga.data.lidar import accumulate_sweeps
from vlga.data.sample import SampleBuilder, SampleConfig
from vlga.data.source import Agents, CameraView, SourceSample
from vlga.data.tables import NuScenesTables, Record


class NuScenesSource:
    """Keyframes of one dataset version, read in their LIDAR_TOP frame: a `vlga.data.source.SampleSource`.

    ``config`` gives the LiDAR sweeps accumulated, the horizon, the minimum returns a box needs and the
    categories the collision check adds (``future_obstacles``).
    """

    def __init__(self, tables: NuScenesTables, config: SampleConfig) -> None:
        self.tables = tables
        self.config = config
        self.root: Path = tables.root
        self._instance_index: dict[str, dict[str, int]] = {}

    def instance_index(self, scene: Record) -> dict[str, int]:
        """Instance token -> index in order of first appearance within the scene."""
        if scene["token"] not in self._instance_index:
            index: dict[str, int] = {}
            for sample in self.tables.scene_samples(scene):
                for ann in self.tables.annotations(sample):
                    index.setdefault(ann["instance_token"], len(index))
            self._instance_index[scene["token"]] = index
        return self._instance_index[scene["token"]]

    def read(self, sample_token: str) -> SourceSample:
        t, cfg = self.tables, self.config
        sample = t.get("sample", sample_token)
        scene = t.get("scene", sample["scene_token"])
        lidar_sd = t.keyframe_data(sample, LIDAR)
        global_to_lidar = invert_pose(t.frame(lidar_sd).sensor_to_global)
        points = accumulate_sweeps(t, lidar_sd, cfg.num_sweeps)
        cameras = [self._camera(t.keyframe_data(sample, cam), cam, global_to_lidar) for cam in CAMERAS]
        future = neighbour_samples(t, sample, cfg.fut_steps, "next")
        past = neighbour_samples(t, sample, cfg.past_steps, "prev")[::-1]
        index = self.instance_index(scene)
        return SourceSample(
            sample_token=sample_token,
            scene_token=scene["token"],
            cameras=cameras,
            points_lidar=points,
            ego_future=waypoints(t, future, global_to_lidar),
            ego_past=waypoints(t, past, global_to_lidar),
            ego_status=ego_status(t, sample, scene),
            agents=self._agents(sample, global_to_lidar, index),
            future_agents=[
                None if later is None else self._agents(later, global_to_lidar, index) for later in future
            ],
            future_obstacles=None if not cfg.collision_categories else [
                None if later is None else obstacle_boxes(t, later, cfg.collision_categories, global_to_lidar)
                for later in future
            ],
            scene_description=scene.get("description"),
        )

    def _camera(self, sd: Record, cam: str, global_to_lidar: np.ndarray) -> CameraView:
        native_hw = (int(sd.get("height", 0)), int(sd.get("width", 0)))
        if min(native_hw) <= 0:
            raise DataError(f"sample_data {sd['token']}: {cam} needs positive 'height' and 'width' fields")
        k_native = self.tables.intrinsics(sd)
        # Each camera through its own ego pose: cameras fire at different instants than the LiDAR.
        to_lidar = global_to_lidar @ self.tables.frame(sd).sensor_to_global
        return CameraView(k_native, native_hw, to_lidar, sd["filename"])

    def _agents(self, sample: Record, global_to_lidar: np.ndarray, index: dict[str, int]) -> Agents:
        annotations = detection_annotations(self.tables, sample, self.config.min_box_points)
        return boxes_in_frame(self.tables, annotations, global_to_lidar, index)


def nuscenes_builder(tables: NuScenesTables, config: SampleConfig) -> SampleBuilder:
    """The sample builder over nuScenes-format tables at ``config``'s image size and depth range."""
    return SampleBuilder(NuScenesSource(tables, config), config.image_hw, config.depth_range_m)
