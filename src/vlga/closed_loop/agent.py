"""``VLGAAgent``: the CARLA leaderboard agent Bench2Drive runs (``--agent`` points at this module).

Per tick: decode the sensors, locate the ego (GNSS at the LiDAR mount, compass), advance along the route
to get the target point and its command, build the batch-format input, plan 3 s of waypoints and turn them
into steer / throttle / brake with ``TrajectoryController``; under the harness, log the ego's state to
``metric_info.json`` for Efficiency / Comfortness (`vlga.closed_loop.metric_info`).

PRIVILEGED exception: a policy whose geometry expert reads the GT pointmap (the ablation's oracle,
``privileged_geometry``) also gets, each tick, the LiDAR pointmap the embedded simulator raycasts from its scene
(`vlga.sim.gt_pointmap`, handed over by ``use_world``); its scores are an oracle's. Without a world (the CARLA
leaderboard) such a policy is refused; any other policy never casts a ray.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from vlga.closed_loop.config import AgentConfig, load_agent_config, split_harness_path
from vlga.closed_loop.control import make_control
from vlga.closed_loop.ego_history import DeadReckoning, EgoHistory
from vlga.closed_loop.geo import GeoReference, compass_to_yaw, world_to_vlga
from vlga.closed_loop.metric_info import METRIC_INFO_FILE, MetricInfoRecorder, actor_metric_frame
from vlga.closed_loop.observation import EgoReading, ego_reading, model_batch, rig_calibration
from vlga.closed_loop.pid import ControlOutput, TrajectoryController
from vlga.closed_loop.planner import Planner, load_planner
from vlga.closed_loop.rigs import RIGS
from vlga.closed_loop.route import RouteFollower
from vlga.closed_loop.sensors import SensorFrame, read_sensors, sensor_specs
from vlga.config import ConfigError
from vlga.conventions.horizon import NUM_FUTURE_STEPS
from vlga.conventions.rig import CAMERAS
from vlga.data.bench2drive.commands import b2d_command_index, three_way_command

try:
    from leaderboard.autoagents.autonomous_agent import AutonomousAgent, Track
except ImportError:
    from vlga.closed_loop.base import AutonomousAgent, Track

#: What a policy that reads the GT pointmap is given (``VLGAAgent.privileged``).
PRIVILEGED_POINTMAP = "GT LiDAR pointmap the simulator raycasts from its scene (oracle geometry)"


def get_entry_point() -> str:
    """Name of the agent class, as the leaderboard looks it up."""
    return "VLGAAgent"


class VLGAAgent(AutonomousAgent):
    """Sensors track agent; ``setup`` takes the agent config path, with or without the ``+<save name>``
    suffixes Bench2Drive's harness appends (`split_harness_path`)."""

    cfg: AgentConfig
    planner: Planner
    last_output: ControlOutput | None
    #: The last plan, (6, 2) m in the vlga LIDAR frame at the GNSS mount; None before the first tick.
    planned_trajectory: np.ndarray | None
    #: Cameras read from ``input_data``, in batch order.
    camera_names: tuple[str, ...] = CAMERAS
    #: The harness's ``+<save_name>`` suffix of the config path; None when built through ``configure``.
    save_name: str | None = None
    #: The privileged input the agent reads, in words (`vlga drive` records it); None: sensors only.
    privileged: str | None = None

    def setup(self, path_to_conf_file: str) -> None:
        config_path, self.save_name = split_harness_path(path_to_conf_file)
        self.configure(load_agent_config(config_path))

    def configure(self, cfg: AgentConfig) -> None:
        """Everything ``setup`` does once the config is read."""
        self.track = Track.SENSORS
        self.cfg = cfg
        self.device = torch.device(cfg.device)
        self.rig = RIGS[cfg.rig]
        self.planner = self._load_planner()
        self.controller = TrajectoryController(cfg.controller)
        self.intrinsics, self.cam_to_lidar = rig_calibration(cfg.image_size, self.rig)
        self.history = EgoHistory()
        self.odometry = DeadReckoning(self.rig.lidar.x) if cfg.past_source == "dead_reckoning" else None
        self.route: RouteFollower | None = None
        self.geo: GeoReference | None = None
        self.yaw = 0.0
        self.last_output = None
        self.planned_trajectory = None
        self.step = -1
        self.controller_s = 0.0
        self.metric_info = self._metric_recorder()
        self.privileged = PRIVILEGED_POINTMAP if getattr(self.planner, "reads_gt_pointmap", False) else None
        if self.privileged is not None and cfg.rig != "synth":
            raise ConfigError(f"rig: '{cfg.rig}', but the policy reads the GT pointmap, which is in the synthetic "
                              f"rig's LIDAR_TOP frame; set rig: synth")
        self.gt_pointmap: Any = None

    def use_world(self, world: Any) -> None:
        """PRIVILEGED: `vlga drive` hands over its world (a `vlga.sim.world.SimWorld`). A policy that reads the GT
        pointmap takes the world's (``world.gt_pointmap``) for its cameras; any other ignores the world."""
        if self.privileged is None:
            return
        self.gt_pointmap = world.gt_pointmap(self.intrinsics, self.cam_to_lidar, self.cfg.image_size,
                                             self.cfg.gt_pointmap_sweeps)

    def _load_planner(self) -> Planner:
        """The trained policy the config names, on the config's device; a baseline agent overrides this."""
        return load_planner(self.cfg.planner_config, self.cfg.checkpoint, device=self.device,
                            quantize=self.cfg.quantize, compile=self.cfg.compile)

    def _metric_recorder(self) -> MetricInfoRecorder | None:
        """``<metric_dir or $SAVE_PATH>/<save name>/metric_info.json``; None when neither is set."""
        root = self.cfg.metric_dir or os.environ.get("SAVE_PATH")
        if not root:
            return None
        name = self.save_name or time.strftime("%m_%d_%H_%M_%S")
        return MetricInfoRecorder(Path(root) / name / METRIC_INFO_FILE)

    def sensors(self) -> list[dict[str, Any]]:
        return sensor_specs(self.rig, cameras=bool(self.camera_names))

    def _start_route(self) -> None:
        """Route points from the world-coordinate plan; its first GNSS/world pair fixes the geo-reference."""
        if not self._global_plan_world_coord or not self._global_plan:
            raise RuntimeError("VLGAAgent: no route (set_global_plan was not called)")
        points = np.array([[tr.location.x, tr.location.y] for tr, _ in self._global_plan_world_coord])
        options = [int(getattr(option, "value", option)) for _, option in self._global_plan_world_coord]
        gnss = self._global_plan[0][0]
        self.geo = GeoReference.from_pair(points[0, 0], points[0, 1], float(gnss["lat"]), float(gnss["lon"]))
        self.route = RouteFollower(points, options, self.cfg.route_min_distance_m,
                                   self.cfg.route_max_distance_m)

    def _ego_status(self, frame: SensorFrame) -> EgoReading:
        """Speedometer, IMU and the previous tick's steer (what UniDriveVLA's Bench2Drive status reads) on
        LIDAR axes; zeros unless the status comes from sensors."""
        if self.cfg.ego_status_source != "sensors":
            return EgoReading()
        return ego_reading(frame, self.last_output.steer if self.last_output is not None else 0.0)

    def _plan(self, batch: dict[str, torch.Tensor]) -> np.ndarray:
        autocast = (torch.autocast(device_type=self.device.type, dtype=torch.bfloat16)
                    if self.cfg.dtype == "bfloat16" else contextlib.nullcontext())
        with torch.no_grad(), autocast:
            traj = self.planner.plan(batch, self.cfg.ego_status_source)
        traj = traj.detach().float().cpu().numpy()
        if traj.shape != (1, NUM_FUTURE_STEPS, 2):
            raise ValueError(f"planner returned shape {traj.shape}, expected (1, {NUM_FUTURE_STEPS}, 2)")
        return traj[0]

    def run_step(self, input_data: dict[str, Any], timestamp: float) -> Any:
        if self.privileged is not None and self.gt_pointmap is None:
            raise RuntimeError("VLGAAgent: the policy's geometry expert reads the GT pointmap (an oracle), which "
                               "only vlga drive's embedded simulator gives (use_world); it cannot drive here")
        if self.route is None:
            self._start_route()
        frame = read_sensors(input_data, self.cfg.image_size, self.cfg.jpeg_quality, self.camera_names)
        xy = self.geo.to_xy(frame.lat, frame.lon)
        if not math.isnan(frame.compass):
            self.yaw = compass_to_yaw(frame.compass)
        target_world, road_option = self.route.step(xy)
        target = world_to_vlga(target_world, xy, self.yaw)
        # Dead-reckoned positions share the world's axes, not its origin: only their differences are used.
        here = xy if self.odometry is None else self.odometry.update(timestamp, frame.speed, self.yaw)
        past, past_mask = self.history.past_waypoints(timestamp, here, self.yaw)
        self.history.add(timestamp, here)
        batch = model_batch(frame.images, self.intrinsics, self.cam_to_lidar, past, past_mask,
                            self._ego_status(frame), three_way_command(road_option),
                            b2d_command_index(road_option), target, self.device)
        if self.gt_pointmap is not None:
            pointmap, valid = self.gt_pointmap.read()
            batch["pointmap"] = torch.from_numpy(pointmap).unsqueeze(0).to(self.device)
            batch["pointmap_valid"] = torch.from_numpy(valid).unsqueeze(0).to(self.device)
        self.planned_trajectory = self._plan(batch)
        start = time.perf_counter()
        self.last_output = self.controller.step(self.planned_trajectory, frame.speed, target)
        self.controller_s += time.perf_counter() - start
        self.step += 1
        # The leaderboard's base class finds the ego actor (``hero_actor``); without one nothing is logged.
        hero = getattr(self, "hero_actor", None)
        if self.metric_info is not None and hero is not None:
            self.metric_info.add(self.step, actor_metric_frame(hero))
        return make_control(self.last_output.steer, self.last_output.throttle, self.last_output.brake)

    def time_split(self) -> dict[str, float]:
        """ms per tick so far: the plan's parts (a :class:`CheckpointPlanner`'s ``times``; ``per step`` is one
        sampling step), the controller and, for an oracle, the privileged GT pointmap's (``gt lidar``: the
        10 Hz raycast and the merge of the sweeps; ``gt projection``: into every camera)."""
        ticks = max(self.step + 1, 1)
        planner_times = getattr(self.planner, "times", {})
        split = {k: 1e3 * v / ticks for k, v in planner_times.items()}
        steps = getattr(self.planner, "sample_steps", None)
        if "steps" in split and steps:
            split["per step"] = split["steps"] / steps
        split["controller"] = 1e3 * self.controller_s / ticks
        if self.gt_pointmap is not None:
            split.update({f"gt {k}": 1e3 * v / ticks for k, v in self.gt_pointmap.times.items()})
        return split

    def destroy(self) -> None:
        if self.step >= 0:  # one line per route: where its ticks' time went
            parts = ", ".join(f"{k} {v:.2f}" for k, v in self.time_split().items())
            print(f"VLGAAgent{' ' + self.save_name if self.save_name else ''}: ms per tick over {self.step + 1} "
                  f"ticks: {parts}", file=sys.stderr)
        if self.metric_info is not None:
            self.metric_info.close()
        self.planner = None
        if torch.cuda.is_available():
            torch.cuda.empty_cache()
