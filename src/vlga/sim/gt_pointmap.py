"""PRIVILEGED: the GT LiDAR pointmap of the embedded world, for a policy whose geometry expert reads it (the
ablation's oracle, `vlga.experts.privileged_geometry`). It reads the simulator's scene, which no real car and
no CARLA leaderboard run has, so a score driven with it is an oracle's, never a deployable policy's.

Built the way the dataset builds it (`vlga.data`), with the dataset's own functions: the world's LIDAR_TOP
(`SynthLidar` with the world's SynthConfig beams, azimuths and range) casts a sweep at the writer's 10 Hz
(``LIDAR_PERIOD_S``) on the simulator's clock, from the ego's pose at that instant; each tick the newest
``num_sweeps + 1`` sweeps, their points rounded to float32 as the ``.pcd.bin`` stores them, are merged into
the current LIDAR_TOP frame (`merge_sweeps`, the poses the simulated ego drove), projected into the agent's
cameras at its image size (`project_pointmap`) and densified (`densify_pointmap`). The sweeps before the route
are the scripted ego's, as the writer records ``pre_sweeps`` of them before a scene's first keyframe, so at
the route's first tick the pointmap is the dataset's of the scene's first keyframe for cameras without a time
offset (tests/sim/test_gt_pointmap.py). The frame is the synthetic rig's LIDAR_TOP, so the agent must see
the synthetic rig.
"""

from __future__ import annotations

import time
from collections import deque
from typing import TYPE_CHECKING

import numpy as np

from vlga.data.geometry import invert_pose
from vlga.data.lidar import merge_sweeps
from vlga.data.pointmap import densify_pointmap, project_pointmap
from vlga.data.synth.lidar import SynthLidar
from vlga.data.synth.rig import lidar_to_ego
from vlga.data.synth.writer import LIDAR_PERIOD_S, pose_matrix

if TYPE_CHECKING:
    from vlga.sim.world import SimWorld

#: A tick this close before a sweep's time takes it (the 20 Hz clock sums 0.05 s steps).
_CLOCK_EPS_S = 1e-6


class GroundTruthPointmap:
    """The world's GT pointmap for cameras ``intrinsics`` (V, 3, 3) at ``image_hw`` (H, W) with camera ->
    LIDAR_TOP ``cam_to_lidar`` (V, 4, 4), from the newest ``num_sweeps + 1`` sweeps. ``times``: seconds spent
    so far per part of :meth:`read`: ``lidar`` (casting the sweep due, merging the sweeps into the current frame)
    and ``projection`` (into every camera, densified); the sweeps before the route, cast once when it is built,
    are not counted."""

    def __init__(self, world: SimWorld, intrinsics: np.ndarray, cam_to_lidar: np.ndarray,
                 image_hw: tuple[int, int], num_sweeps: int) -> None:
        if num_sweeps < 0:
            raise ValueError(f"num_sweeps must be at least 0, got {num_sweeps}")
        config = world.route.world
        self.world = world
        self.lidar = SynthLidar(config.lidar_beams, config.lidar_azimuths, config.lidar_range_m)
        self.intrinsics = np.asarray(intrinsics, dtype=np.float64)
        self.lidar_to_camera = [invert_pose(np.asarray(c, dtype=np.float64)) for c in cam_to_lidar]
        self.image_hw = (int(image_hw[0]), int(image_hw[1]))
        #: (sensor -> world pose, (N, 3) float32 points in that sensor's frame, cast time s), oldest first.
        self.sweeps: deque[tuple[np.ndarray, np.ndarray, float]] = deque(maxlen=num_sweeps + 1)
        self.times = {"lidar": 0.0, "projection": 0.0}
        scenario, start = world.scenario, world.time_s
        for j in range(min(num_sweeps, config.pre_sweeps), 0, -1):
            t = start - j * LIDAR_PERIOD_S
            xy, yaw = scenario.ego_pose(np.array([t]))
            self._cast(t, pose_matrix(xy[0], float(yaw[0])))
        self._next_sweep_s = start

    def _cast(self, t_s: float, ego_to_world: np.ndarray) -> None:
        sweep = self.lidar.sweep(self.world.scenario, t_s, ego_to_world)
        self.sweeps.append((sweep.sensor_to_world, sweep.xyz.astype(np.float32), t_s))

    def points(self) -> np.ndarray:
        """(N, 3) float64 m: the sweeps in the current LIDAR_TOP frame, the newest first (the dataset's order),
        casting the sweep that is due now (:meth:`read` calls this)."""
        world = self.world
        ego = pose_matrix(world.ego.xy, world.ego.yaw_rad)
        if world.time_s >= self._next_sweep_s - _CLOCK_EPS_S:
            self._cast(world.time_s, ego)
            self._next_sweep_s += LIDAR_PERIOD_S
        sweeps = list(reversed(self.sweeps))
        # A sweep cast this tick is the reference frame itself, its points as they are (the dataset's keyframe).
        fresh = sweeps[0][2] == world.time_s
        reference = sweeps[0][1] if fresh else np.zeros((0, 3), dtype=np.float32)
        earlier = [(pose, xyz) for pose, xyz, _ in sweeps[1 if fresh else 0:]]
        return merge_sweeps(reference, ego @ lidar_to_ego(), earlier)

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """-> pointmap (V, H, W, 3) float32 m in the current LIDAR_TOP frame (0 where invalid) and validity
        (V, H, W) bool, at the world's current time and ego pose."""
        start = time.perf_counter()
        points = self.points()
        merged = time.perf_counter()
        pointmap, valid = [], []
        for to_camera, k in zip(self.lidar_to_camera, self.intrinsics, strict=True):
            sparse = project_pointmap(points, to_camera, k, self.image_hw)
            dense = densify_pointmap(sparse.flat_index, sparse.xyz_lidar, self.image_hw)
            pointmap.append(dense[0])
            valid.append(dense[1])
        self.times["lidar"] += merged - start
        self.times["projection"] += time.perf_counter() - merged
        return np.stack(pointmap), np.stack(valid)
