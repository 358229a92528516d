"""``vlga drive --video``: one MP4 per route, a frame per tick: the synthetic rig's six cameras with the
agent's planned trajectory drawn, beside a BEV of the ego, the agents and the route."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from vlga.closed_loop.rigs import RIGS
from vlga.closed_loop.sensors import sensor_specs
from vlga.sim.sensors import CAMERA, GNSS, SensorSuite, camera_model
from vlga.sim.vehicle import box_corners
from vlga.sim.world import SimWorld, footprints
from vlga.viz.bev import blank_canvas, draw_bev_trajectory, draw_boxes, metres_to_pixels
from vlga.viz.camera import draw_trajectory
from vlga.viz.colors import AGENT_BGR, EGO_BGR, GT_BGR, PRED_BGR
from vlga.viz.panel import render_panel

FPS = 20
BEV_PX, BEV_PX_PER_M = 448, 6.0


def _plan_frame(origin_ego: np.ndarray) -> np.ndarray:
    """(4, 4) vlga frame (x right, y forward, z up) at ``origin_ego`` -> synthetic ego frame (y left)."""
    pose = np.array([[0.0, 1.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    pose[:3, 3] = origin_ego
    return pose


class RouteVideo:
    """Writes ``path`` frame by frame; the plan is read from the agent's ``planned_trajectory`` (6, 2) m in
    the vlga frame at its GNSS mount (at the vehicle's reference point for an agent without GNSS)."""

    def __init__(self, path: Path, agent_sensors: list[dict[str, Any]]) -> None:
        self.suite = SensorSuite([s for s in sensor_specs(RIGS["synth"]) if s["type"] == CAMERA])
        gnss = [s for s in SensorSuite(agent_sensors).sensors if s.type == GNSS]
        self.plan_to_ego = _plan_frame(gnss[0].to_ego[:3, 3] if gnss else np.zeros(3))
        self.path, self.writer = path, None

    def add(self, world: SimWorld, input_data: dict[str, Any], agent: Any, caption: str) -> None:
        plan = getattr(agent, "planned_trajectory", None)
        views = []
        for sensor in self.suite.sensors:
            own = input_data.get(sensor.id)
            bgra = own[1] if own is not None and isinstance(own[1], np.ndarray) and own[1].ndim == 3 else \
                self.suite.read_one(sensor, world)
            image = np.ascontiguousarray(bgra[:, :, :3])
            if plan is not None:
                cam_to_ego, k, _ = camera_model(sensor)
                cam_to_plan = np.linalg.inv(self.plan_to_ego) @ cam_to_ego
                image = draw_trajectory(image, plan, k, cam_to_plan, PRED_BGR, -self.plan_to_ego[2, 3], 2)
            views.append(image)
        frame = render_panel(np.stack(views), self._bev(world, plan), "BEV")
        cv2.putText(frame, caption, (8, frame.shape[0] - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                    cv2.LINE_AA)
        if self.writer is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), FPS,
                                          (frame.shape[1], frame.shape[0]))
            if not self.writer.isOpened():
                raise OSError(f"{self.path}: OpenCV cannot write MP4 here")
        self.writer.write(frame)

    def _bev(self, world: SimWorld, plan: np.ndarray | None) -> np.ndarray:
        e = world.ego
        c, s = np.cos(e.yaw_rad), np.sin(e.yaw_rad)
        origin = e.xy + self.plan_to_ego[0, 3] * np.array([c, s]) + self.plan_to_ego[1, 3] * np.array([-s, c])

        def to_plan(xy: np.ndarray) -> np.ndarray:
            rel = np.asarray(xy) - origin
            return np.stack([rel[..., 0] * s - rel[..., 1] * c, rel[..., 0] * c + rel[..., 1] * s], axis=-1)

        canvas = blank_canvas(BEV_PX)
        route = np.round(metres_to_pixels(to_plan(world.route.xy), BEV_PX, BEV_PX_PER_M)).astype(np.int32)
        cv2.polylines(canvas, [route], False, GT_BGR, 1, cv2.LINE_AA)
        draw_boxes(canvas, to_plan(footprints(*world.agent_boxes())), BEV_PX_PER_M, AGENT_BGR)
        ego = np.round(metres_to_pixels(to_plan(box_corners(world.params, e)), BEV_PX, BEV_PX_PER_M))
        cv2.fillPoly(canvas, [ego.astype(np.int32)], EGO_BGR, cv2.LINE_AA)
        if plan is not None:
            draw_bev_trajectory(canvas, plan, BEV_PX_PER_M, PRED_BGR)
        return canvas

    def close(self) -> None:
        if self.writer is not None:
            self.writer.release()

