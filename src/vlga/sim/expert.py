"""The privileged rule-based expert: it reads the world state instead of sensors.

Lateral: pure pursuit of the dense route from the rear axle, with a speed-dependent look-ahead. Longitudinal:
the route's speed limit, capped by the speed from which it can still stop ``STANDSTILL_M`` behind the
nearest agent whose footprint enters the ego's corridor along the route (plus that agent's own speed along
the route), held by a proportional acceleration command with drag feed-forward. It knows the vehicle's
limits, so commands are in CARLA's units for exactly this vehicle.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from vlga.closed_loop.base import AutonomousAgent, Track
from vlga.closed_loop.control import make_control
from vlga.sim.world import SimWorld, footprints

LOOKAHEAD_MIN_M, LOOKAHEAD_PER_MPS, LOOKAHEAD_MAX_M = 3.0, 0.6, 12.0
CORRIDOR_MARGIN_M = 0.4
SCAN_AHEAD_M = 40.0
STANDSTILL_M = 1.5
COMFORT_DECEL_MPS2 = 2.5
SPEED_GAIN_PER_S = 1.5
#: Points of the drawn plan: 6 at 0.5 s (the policy's horizon), in the vlga frame at the rear axle.
PLAN_STEPS, PLAN_DT_S = 6, 0.5


class PrivilegedExpert(AutonomousAgent):
    """A leaderboard-shaped agent; the simulator hands it the world through ``use_world``."""

    planned_trajectory: np.ndarray | None = None
    privileged = "world state (agents' boxes and velocities, the route)"

    def setup(self, path_to_conf_file: str) -> None:
        self.track = Track.SENSORS
        self.world: SimWorld | None = None

    def sensors(self) -> list[dict[str, Any]]:
        return []

    def use_world(self, world: SimWorld) -> None:
        self.world = world

    def run_step(self, input_data: dict[str, Any], timestamp: float) -> Any:
        if self.world is None:
            raise RuntimeError("PrivilegedExpert: no world (the simulator calls use_world first)")
        world, ego = self.world, self.world.ego
        route, params = world.route, world.params
        nearest = int(np.argmin(np.linalg.norm(route.xy - ego.xy, axis=1)))
        s_ego = route.s_m[nearest]

        lookahead = float(np.clip(LOOKAHEAD_MIN_M + LOOKAHEAD_PER_MPS * ego.speed_mps, LOOKAHEAD_MIN_M,
                                  LOOKAHEAD_MAX_M))
        target = route.xy[min(int(np.searchsorted(route.s_m, s_ego + lookahead)), len(route.xy) - 1)]
        c, s = math.cos(ego.yaw_rad), math.sin(ego.yaw_rad)
        rel = target - ego.xy
        forward, left = rel[0] * c + rel[1] * s, -rel[0] * s + rel[1] * c
        distance = max(math.hypot(forward, left), 1e-3)
        wheel_angle = math.atan(2.0 * params.wheelbase_m * left / distance**2)
        steer = float(np.clip(-math.degrees(wheel_angle) / params.max_steer_deg, -1.0, 1.0))

        desired = min(route.speed_limit_mps, self._safe_speed(world, s_ego))
        resistance = params.rolling_mps2 + params.drag_per_m * ego.speed_mps**2
        accel = SPEED_GAIN_PER_S * (desired - ego.speed_mps)
        throttle = float(np.clip((accel + resistance) / params.max_accel_mps2, 0.0, 1.0)) if accel > -0.2 else 0.0
        brake = float(np.clip(-accel / params.max_brake_mps2, 0.0, 1.0)) if accel < -0.2 else 0.0
        if desired < 0.05:
            throttle, brake = 0.0, 1.0
        self.planned_trajectory = self._plan(world, s_ego, desired)
        return make_control(steer, throttle, brake)

    def _safe_speed(self, world: SimWorld, s_ego: float) -> float:
        """Speed from which the ego stops STANDSTILL_M behind the first agent in its corridor ahead."""
        route, params = world.route, world.params
        corners = footprints(*world.agent_boxes())  # (A, 4, 2)
        if not len(corners):
            return math.inf
        flat = corners.reshape(-1, 2)
        nearest = np.argmin(np.linalg.norm(flat[:, None] - route.xy[None], axis=-1), axis=1)
        rel = flat - route.xy[nearest]
        fwd = route.forward[nearest]
        along = route.s_m[nearest] + np.einsum("ij,ij->i", rel, fwd)
        lateral = fwd[:, 0] * rel[:, 1] - fwd[:, 1] * rel[:, 0]
        along, lateral = along.reshape(-1, 4), lateral.reshape(-1, 4)
        half = params.width_m / 2 + CORRIDOR_MARGIN_M
        front = s_ego + params.centre_ahead_m + params.length_m / 2
        in_corridor = (lateral.min(1) < half) & (lateral.max(1) > -half)
        ahead = (along.max(1) > front - 0.5) & (along.min(1) < front + SCAN_AHEAD_M)
        blocking = np.flatnonzero(in_corridor & ahead)
        if not len(blocking):
            return math.inf
        velocities = world.agent_velocities()
        speeds = []
        for a in blocking:
            gap = along[a].min() - front - STANDSTILL_M
            own = max(0.0, float(velocities[a] @ route.forward[nearest[4 * a]]))
            speeds.append(math.sqrt(own**2 + 2.0 * COMFORT_DECEL_MPS2 * max(gap, 0.0)) if gap > 0 else 0.0)
        return min(speeds)

    def _plan(self, world: SimWorld, s_ego: float, speed_mps: float) -> np.ndarray:
        """The next 3 s along the route at ``speed_mps``: (6, 2) m, vlga axes (x right, y forward)."""
        route, ego = world.route, world.ego
        s = s_ego + speed_mps * PLAN_DT_S * np.arange(1, PLAN_STEPS + 1)
        points = np.stack([np.interp(s, route.s_m, route.xy[:, 0]), np.interp(s, route.s_m, route.xy[:, 1])], -1)
        rel = points - ego.xy
        c, s_ = math.cos(ego.yaw_rad), math.sin(ego.yaw_rad)
        return np.stack([rel[:, 0] * s_ - rel[:, 1] * c, rel[:, 0] * c + rel[:, 1] * s_], -1)


def get_entry_point() -> str:
    return "PrivilegedExpert"
