"""One route's world in closed loop: the scene's scripted agents, moving as the generator scripts them, and
the simulated ego, which stops where it drives into an agent's box."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from vlga.data.synth.render import GroundPolygons, road_polygons
from vlga.data.synth.world import PATH_STEP_M
from vlga.sim.gt_pointmap import GroundTruthPointmap
from vlga.sim.routes import SimRoute
from vlga.sim.vehicle import VehicleParams, VehicleState, box_corners, step, stopped

#: Agents' velocities are central differences over this time step.
VELOCITY_DT_S = 0.05


def footprints(centres: np.ndarray, sizes_wlh: np.ndarray, yaws: np.ndarray) -> np.ndarray:
    """Boxes (A, 3) / (A, 3) / (A,) -> (A, 4, 2) ground footprints in world metres."""
    c, s = np.cos(yaws), np.sin(yaws)
    half = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]])[None] * np.stack(
        [sizes_wlh[:, 1] / 2, sizes_wlh[:, 0] / 2], axis=-1)[:, None]
    x = centres[:, None, 0] + half[..., 0] * c[:, None] - half[..., 1] * s[:, None]
    y = centres[:, None, 1] + half[..., 0] * s[:, None] + half[..., 1] * c[:, None]
    return np.stack([x, y], axis=-1)


def overlapping(box: np.ndarray, others: np.ndarray) -> np.ndarray:
    """(4, 2) convex quad vs (A, 4, 2) quads -> (A,) bool, by separating axes (edge normals of both)."""
    if len(others) == 0:
        return np.zeros(0, dtype=bool)
    quads = np.concatenate([np.broadcast_to(box, others.shape)[:, None], others[:, None]], axis=1)
    edges = np.roll(quads, -1, axis=2) - quads  # (A, 2, 4, 2)
    axes = np.stack([-edges[..., 1], edges[..., 0]], axis=-1).reshape(len(others), 8, 2)
    project_a = np.einsum("akc,pc->akp", axes, box)  # (A, 8, 4)
    project_b = np.einsum("akc,apc->akp", axes, others)
    separated = (project_a.max(-1) < project_b.min(-1)) | (project_b.max(-1) < project_a.min(-1))
    return ~separated.any(axis=1)


@dataclass(frozen=True)
class Contact:
    """The ego touching agent ``agent`` after a step, at ``ego_speed_mps`` before the impact."""

    agent: int
    ego_speed_mps: float


class SimWorld:
    """Time, the ego's state and the scene's agents; ``tick`` advances all of them by ``dt_s``."""

    def __init__(self, route: SimRoute, params: VehicleParams = VehicleParams()) -> None:
        self.route = route
        self.scenario = route.scenario
        self.params = params
        self.time_s = 0.0
        self.frame = 0
        self.ego = VehicleState(float(route.xy[0, 0]), float(route.xy[0, 1]), float(route.heading_rad[0]),
                                self.scenario.ego.v0_mps)
        self.ground: GroundPolygons = road_polygons(self.scenario.road)
        self.categories = [a.category for a in self.scenario.agents]

    def agent_boxes(self, t_s: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Agents at ``t_s`` (default now): centres (A, 3), sizes wlh (A, 3), yaws (A,), world frame."""
        return self.scenario.agent_boxes(self.time_s if t_s is None else t_s)

    def gt_pointmap(self, intrinsics: np.ndarray, cam_to_lidar: np.ndarray, image_hw: tuple[int, int],
                    num_sweeps: int) -> GroundTruthPointmap:
        """PRIVILEGED: this world's GT LiDAR pointmap for an agent's cameras, built as the dataset builds it
        (`vlga.sim.gt_pointmap`); for an oracle policy only."""
        return GroundTruthPointmap(self, intrinsics, cam_to_lidar, image_hw, num_sweeps)

    def agent_velocities(self) -> np.ndarray:
        """(A, 2) world velocities now, m/s."""
        before = self.agent_boxes(self.time_s - VELOCITY_DT_S)[0]
        after = self.agent_boxes(self.time_s + VELOCITY_DT_S)[0]
        return (after[:, :2] - before[:, :2]) / (2 * VELOCITY_DT_S)

    def ego_box(self, state: VehicleState | None = None) -> np.ndarray:
        return box_corners(self.params, self.ego if state is None else state)

    def road_offset(self, xy: np.ndarray) -> tuple[float, float]:
        """World point -> (arc length, lateral offset, left positive) on the scene's road."""
        road = self.scenario.road
        i = int(np.argmin(np.linalg.norm(road.xy - xy, axis=1)))
        heading = road.heading[i]
        rel = np.asarray(xy) - road.xy[i]
        along = rel[0] * np.cos(heading) + rel[1] * np.sin(heading)
        lateral = -rel[0] * np.sin(heading) + rel[1] * np.cos(heading)
        return float(road.s[i] + np.clip(along, -PATH_STEP_M, PATH_STEP_M)), float(lateral)

    def tick(self, control: Any, dt_s: float) -> list[Contact]:
        """Apply ``control`` for ``dt_s``; agents move on. An ego that drives into a box stops short of it."""
        before = self.ego
        after = step(self.params, before, control, dt_s)
        self.time_s += dt_s
        self.frame += 1
        boxes = footprints(*self.agent_boxes())
        touching = overlapping(self.ego_box(after), boxes)
        entered = touching & ~overlapping(self.ego_box(before), boxes)
        if entered.any():
            after = stopped(before)
        self.ego = after
        return [Contact(int(a), before.speed_mps) for a in np.flatnonzero(touching)]
