"""Source adapter for Bench2Drive routes: per-frame CARLA annotations, camera JPEGs and LiDAR sweeps.

A sample token is ``<route>/<frame:05d>``; the route folder is its scene token. Keyframes are 0.5 s apart
(5 frames at the recording's 10 Hz), so the future and past waypoints come from frames ``t + 5k`` and
``t - 5k``. Everything is in the frame's LiDAR frame turned right-handed (x right, y forward, z up), as
nuScenes samples are in LIDAR_TOP. The command is the route's (``command_near`` mapped as the agent maps the
route it drives, ``commands.py``), not the future trajectory's. Extra arrays: ``command_b2d`` (int64, 6-way),
``ego_angular_velocity`` (3,) and ``ego_last_steer`` () (`targets.py`), which UniDriveVLA's Bench2Drive status
reads.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vlga.conventions.horizon import NUM_FUTURE_STEPS, NUM_PAST_STEPS, STEP_S
from vlga.conventions.rig import CAMERAS
from vlga.data.bench2drive.boxes import agent_boxes, world_centers
from vlga.data.bench2drive.commands import b2d_command_index, three_way_command
from vlga.data.bench2drive.frames import cam_to_lidar
from vlga.data.bench2drive.layout import (
    Anno,
    anno_path,
    camera_path,
    field,
    lidar_path,
    matrix,
    read_anno,
    route_frames,
)
from vlga.data.bench2drive.lidar import load_b2d_points
from vlga.data.bench2drive.targets import (
    ego_angular_velocity,
    ego_status,
    last_steer,
    lidar_ego_to_vlga,
    lidar_matrix,
    lidar_origins,
    lidar_world_to_vlga,
)
from vlga.data.bench2drive.visibility import DepthView, depth_path, world_to_std_cam
from vlga.data.errors import DataError
from vlga.data.geometry import transform_points
from vlga.data.source import Agents, CameraView, SourceSample

Frame = tuple[Anno, Path]


class Bench2DriveSource:
    """The frames of ``routes`` (folders under ``root``): a `vlga.data.source.SampleSource`.

    ``lidar_sweeps``: earlier sweeps (one per recorded frame, motion-compensated) added to the current one for
    the pointmaps; ``max_box_distance_m``: BEV range of the agents around the ego of their own frame (the
    current one, then each future keyframe's); ``box_visibility``: keep only the boxes the depth cameras
    see, by the zoo's test (`vlga.data.bench2drive.visibility`).
    """

    def __init__(self, root: Path, routes: list[str], lidar_sweeps: int, max_box_distance_m: float,
                 frame_rate_hz: float, box_visibility: bool = True) -> None:
        self.root = root
        self.box_visibility = box_visibility
        self.lidar_sweeps = lidar_sweeps
        self.max_box_distance_m = max_box_distance_m
        self.step = round(STEP_S * frame_rate_hz)
        self.frame_dt_s = 1.0 / frame_rate_hz
        self.frames = {route: route_frames(root / route) for route in routes}
        self._frame_sets = {route: set(frames) for route, frames in self.frames.items()}

    @staticmethod
    def sample_token(route: str, frame: int) -> str:
        return f"{route}/{frame:05d}"

    def read(self, sample_token: str) -> SourceSample:
        route, t = self._route_and_frame(sample_token)
        anno, path = now = self._frame(route, t)
        w2l = lidar_world_to_vlga(anno, path)
        future = [self._frame(route, t + k * self.step) for k in range(1, NUM_FUTURE_STEPS + 1)]
        past = [self._frame(route, t - k * self.step) for k in range(NUM_PAST_STEPS, 0, -1)]
        road_option = self._road_option(anno, path)
        return SourceSample(
            sample_token=sample_token,
            scene_token=route,
            ego_future=lidar_origins(w2l, future),
            ego_past=lidar_origins(w2l, past),
            ego_status=ego_status(anno, path),
            agents=self._agents(route, t, now, w2l),
            future_agents=self._future_agents(route, t, future, w2l),
            cameras=self._cameras(route, t, now),
            points_lidar=self._lidar_points(route, t, now),
            command=three_way_command(road_option),
            extras={"command_b2d": np.array(b2d_command_index(road_option), dtype=np.int64),
                    "ego_angular_velocity": ego_angular_velocity(anno, path),
                    "ego_last_steer": np.array(last_steer(anno, path), dtype=np.float32)},
        )

    def _route_and_frame(self, sample_token: str) -> tuple[str, int]:
        route, frame = sample_token.rsplit("/", 1)
        return route, int(frame)

    def _frame(self, route: str, frame: int) -> Frame | None:
        if frame not in self._frame_sets[route]:
            return None
        path = anno_path(self.root / route, frame)
        return read_anno(path), path

    @staticmethod
    def _road_option(anno: Anno, path: Path) -> int:
        """The frame's ``command_near`` (a CARLA ``RoadOption`` value), checked."""
        value = field(anno, "command_near", path)
        try:
            b2d_command_index(value)
        except (TypeError, ValueError) as exc:
            raise DataError(f"{path}: field 'command_near': {exc}") from None
        return int(value)

    def _cameras(self, route: str, t: int, now: Frame) -> list[CameraView]:
        anno, path = now
        sensors = field(anno, "sensors", path)
        lidar2ego = lidar_matrix(anno, path, "lidar2ego")
        views = []
        for cam in CAMERAS:
            spec = field(sensors, cam, path, "sensors.")
            where = f"sensors.{cam}."
            native = (int(field(spec, "image_size_y", path, where)),
                      int(field(spec, "image_size_x", path, where)))
            views.append(CameraView(matrix(spec, "intrinsic", path, where, (3, 3)), native,
                                    cam_to_lidar(matrix(spec, "cam2ego", path, where), lidar2ego),
                                    camera_path(Path(route), cam, t).as_posix()))
        return views

    def _lidar_points(self, route: str, t: int, now: Frame) -> np.ndarray:
        """This sweep plus up to ``lidar_sweeps`` earlier ones -> (N, 3) in the current LIDAR frame."""
        w2l = lidar_world_to_vlga(*now)
        clouds = []
        for j in range(t, t - self.lidar_sweeps - 1, -1):
            frame = now if j == t else self._frame(route, j)
            if frame is None:
                break
            ego_to_now = w2l @ np.linalg.inv(lidar_world_to_vlga(*frame)) @ lidar_ego_to_vlga(*frame)
            clouds.append(transform_points(ego_to_now, load_b2d_points(lidar_path(self.root / route, j))))
        return np.concatenate(clouds, axis=0)

    def _agents(self, route: str, t: int, frame: Frame, w2l: np.ndarray) -> Agents:
        """Frame ``t``'s agents within range of its own ego, in the frame ``w2l`` maps to; walkers' speed from
        the recorded frame before it."""
        before = self._frame(route, t - 1)
        views = self._depth_views(route, t, frame) if self.box_visibility else None
        return agent_boxes(*frame, w2l, self.max_box_distance_m, world_centers(*before) if before else None,
                           self.frame_dt_s, views)

    def _depth_views(self, route: str, t: int, frame: Frame) -> list[DepthView]:
        """Frame ``t``'s six depth cameras: intrinsics, world -> camera, size, depth image (read lazily)."""
        anno, path = frame
        sensors = field(anno, "sensors", path)
        views = []
        for cam in CAMERAS:
            spec, where = field(sensors, cam, path, "sensors."), f"sensors.{cam}."
            hw = int(field(spec, "image_size_y", path, where)), int(field(spec, "image_size_x", path, where))
            views.append(DepthView(matrix(spec, "intrinsic", path, where, (3, 3)),
                                   world_to_std_cam(matrix(spec, "world2cam", path, where)), hw,
                                   depth_path(self.root / route, cam, t)))
        return views

    def _future_agents(self, route: str, t: int, future: list[Frame | None], w2l: np.ndarray
                       ) -> list[Agents | None]:
        """Agents at each future keyframe, in the current frame, up to the first missing keyframe.

        Each keyframe keeps the agents in range of the ego *then*, so an instance that has left the range
        is masked at that step, as the zoo's tracks are.
        """
        out: list[Agents | None] = []
        for k, frame in enumerate(future, start=1):
            if frame is None:
                break
            out.append(self._agents(route, t + k * self.step, frame, w2l))
        return out + [None] * (len(future) - len(out))
