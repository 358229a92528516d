"""The leaderboard's route criteria, evaluated on the simulated world after every tick.

Same rules and thresholds as the CARLA leaderboard 2.0 criteria Bench2Drive runs (``RouteCompletionTest``,
``OutsideRouteLanesTest``, ``CollisionTest``, ``MinimumSpeedRouteTest``, ``InRouteTest``,
``ActorBlockedTest``, ``RouteTimeoutBehavior``), with the synthetic road standing in for CARLA's map:
lanes are the ego lane, the oncoming lane and the parking strip of `vlga.data.synth.world`. Red lights,
stop signs, scenario timeouts and emergency vehicles do not exist in this world and never fire.
Progress along the route is the leaderboard's: route point ``i`` is passed once the ego is past the plane
through it normal to the route, looking a few points ahead.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vlga.data.synth.world import LANE_WIDTH_M
from vlga.sim.carla_world import carla_xy
from vlga.sim.routes import SimRoute, lane_index
from vlga.sim.world import Contact, SimWorld

# Infraction keys of a leaderboard route record.
COLLISION_PEDESTRIAN = "collisions_pedestrian"
COLLISION_VEHICLE = "collisions_vehicle"
COLLISION_STATIC = "collisions_layout"
RED_LIGHT = "red_light"
STOP = "stop_infraction"
OUTSIDE_LANES = "outside_route_lanes"
MIN_SPEED = "min_speed_infractions"
YIELD_EMERGENCY = "yield_emergency_vehicle_infractions"
SCENARIO_TIMEOUT = "scenario_timeouts"
ROUTE_DEVIATION = "route_dev"
BLOCKED = "vehicle_blocked"
ROUTE_TIMEOUT = "route_timeout"
INFRACTION_KEYS = (COLLISION_STATIC, COLLISION_PEDESTRIAN, COLLISION_VEHICLE, RED_LIGHT, STOP, OUTSIDE_LANES,
                   MIN_SPEED, YIELD_EMERGENCY, SCENARIO_TIMEOUT, ROUTE_DEVIATION, BLOCKED, ROUTE_TIMEOUT)
#: Infractions that multiply the route's penalty by a fixed factor (the leaderboard's values).
PENALTY_FACTORS = {COLLISION_PEDESTRIAN: 0.5, COLLISION_VEHICLE: 0.6, COLLISION_STATIC: 0.65, RED_LIGHT: 0.7,
                   STOP: 0.8, SCENARIO_TIMEOUT: 0.7, YIELD_EMERGENCY: 0.7}

ALLOWED_OUT_DISTANCE_M = 0.5
COLLISION_RADIUS_M = 5.0
COLLISION_ID_TIME_S = 5.0
COLLISION_MIN_SPEED_MPS = 0.1
COMPLETION_PERCENT = 99.0
COMPLETION_DISTANCE_M = 10.0
DEVIATION_MAX_M = 30.0
DEVIATION_MAX_PERCENT = 30.0
BLOCKED_SPEED_MPS = 0.1
BLOCKED_TIME_S = 60.0
MIN_SPEED_CHECKPOINTS = 20
TIMEOUT_MIN_S = 300.0
TIMEOUT_SPEED_FRACTION = 0.1
#: Bench2Drive stops a route after this many ticks (its TickRuntimeError).
MAX_TICKS = 4000


def _agent_type_id(category: str) -> str:
    """nuScenes category -> the CARLA blueprint family the leaderboard classifies collisions by."""
    if category.startswith("vehicle."):
        return category
    if category.startswith("human."):
        return "walker." + category.split(".", 1)[1]
    return "static.prop." + category.rsplit(".", 1)[-1]


def _collision_kind(type_id: str) -> str:
    if type_id.startswith("static."):
        return COLLISION_STATIC
    return COLLISION_VEHICLE if type_id.startswith("vehicle.") else COLLISION_PEDESTRIAN


def _where(xy: np.ndarray) -> str:
    x, y = carla_xy(xy)
    return f"(x={round(float(x), 3)}, y={round(float(y), 3)}, z=0.0)"


class _Progress:
    """Index of the last route point passed, looking ``window`` points ahead (the leaderboard's test)."""

    def __init__(self, route: SimRoute, window: int) -> None:
        self.points, self.forward, self.window, self.index = route.xy, route.forward, window, 0

    def advance(self, xy: np.ndarray) -> int:
        stop = min(self.index + self.window + 1, len(self.points))
        ahead = np.einsum("ij,ij->i", xy - self.points[self.index:stop], self.forward[self.index:stop]) > 0
        if ahead.any():
            self.index += int(np.flatnonzero(ahead)[-1])
        return self.index


@dataclass
class RouteCriteria:
    """All criteria of one route; ``update`` after each tick, then read ``events``, ``completion_percent``,
    ``failure`` (a leaderboard failure message, empty while none) and ``done``."""

    route: SimRoute
    events: dict[str, list[str]] = field(default_factory=lambda: {k: [] for k in INFRACTION_KEYS})
    completion_percent: float = 0.0
    outside_percent: float = 0.0
    failure: str = ""
    completed: bool = False

    def __post_init__(self) -> None:
        route = self.route
        self.cumulative_m = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(route.xy, axis=0), axis=1))])
        self._completion = _Progress(route, 2)
        self._lanes = _Progress(route, 3)
        self._speed = _Progress(route, 2)
        self._timeout = _Progress(route, 3)
        self._deviation_index = 0
        self._out_of_route_m = 0.0
        self._total_m = self._wrong_m = 0.0
        self._collision_agent: int | None = None  # forgotten COLLISION_ID_TIME_S after the collision
        self._collision_s = 0.0
        self._collision_xy: np.ndarray | None = None  # forgotten once the ego is COLLISION_RADIUS_M away
        self._last_moving_s: float | None = None
        self._checkpoint_m = self.cumulative_m[-1] / MIN_SPEED_CHECKPOINTS
        self._checkpoint_from_m = 0.0
        self._speed_sums = [0.0, 0.0, 0]  # ego speed, background speed, samples
        self._timeout_s = TIMEOUT_MIN_S

    @property
    def done(self) -> bool:
        return self.completed or bool(self.failure)

    def update(self, world: SimWorld, contacts: list[Contact]) -> None:
        xy, t = world.ego.xy, world.time_s
        self._route_completion(xy)
        self._outside_lanes(world)
        self._collisions(world, contacts)
        self._minimum_speed(world)
        self._in_route(xy)
        self._blocked(world)
        self._route_timeout(xy, t)

    # --- the individual tests -------------------------------------------------------------------------
    def _route_completion(self, xy: np.ndarray) -> None:
        index = self._completion.advance(xy)
        self.completion_percent = round(float(100.0 * self.cumulative_m[index] / self.cumulative_m[-1]), 2)
        end = self.route.xy[-1]
        if self.completion_percent > COMPLETION_PERCENT and np.linalg.norm(xy - end) < COMPLETION_DISTANCE_M:
            self.completion_percent, self.completed = 100.0, True

    def _outside_lanes(self, world: SimWorld) -> None:
        """Outside the road's lanes (driving or parking) by more than half a lane + 0.5 m, or in the oncoming
        lane where the route is not (the scenario-controlled wrong-way switch of the leaderboard)."""
        previous = self._lanes.index
        index = self._lanes.advance(world.ego.xy)
        if index == previous:
            return
        _, d = world.road_offset(world.ego.xy)
        lane = int(np.clip(lane_index(d), -1, 1))
        outside = abs(d - lane * LANE_WIDTH_M) > LANE_WIDTH_M / 2 + ALLOWED_OUT_DISTANCE_M
        near_route = lane_index(self.route.d_m[max(0, index - 3):index + 4])
        wrong_way = lane == 1 and 1 not in near_route
        new_m = float(self.cumulative_m[index] - self.cumulative_m[previous])
        self._total_m += new_m
        if outside or wrong_way:
            self._wrong_m += new_m
        if self._wrong_m:
            self.outside_percent = 100.0 * self._wrong_m / self._total_m
            self.events[OUTSIDE_LANES] = [
                f"Agent went outside its route lanes for about {round(self._wrong_m, 3)} meters "
                f"({round(self.outside_percent, 2)}% of the completed route)"]

    def _collisions(self, world: SimWorld, contacts: list[Contact]) -> None:
        """A contact counts unless it is the last collision's agent within 5 s, or within 5 m of the last
        collision, or the ego was (nearly) standing."""
        xy, t = world.ego.xy, world.time_s
        if self._collision_xy is not None and np.linalg.norm(xy - self._collision_xy) > COLLISION_RADIUS_M:
            self._collision_xy = None
        if self._collision_agent is not None and t - self._collision_s > COLLISION_ID_TIME_S:
            self._collision_agent = None
        for contact in contacts:
            if contact.agent == self._collision_agent or self._collision_xy is not None:
                continue
            if contact.ego_speed_mps < COLLISION_MIN_SPEED_MPS:
                continue
            type_id = _agent_type_id(world.categories[contact.agent])
            self._collision_agent, self._collision_s, self._collision_xy = contact.agent, t, xy.copy()
            self.events[_collision_kind(type_id)].append(
                f"Agent collided against object with type={type_id} and id={100 + contact.agent} at {_where(xy)}")

    def _minimum_speed(self, world: SimWorld) -> None:
        """Checkpoints every 1/20 of the route: the ego's mean speed as a percentage of the moving vehicles'."""
        index = self._speed.advance(world.ego.xy)
        if self.cumulative_m[index] - self._checkpoint_from_m > self._checkpoint_m:
            self._close_speed_checkpoint()
            self._checkpoint_from_m = self.cumulative_m[index]
        speeds = np.linalg.norm(world.agent_velocities(), axis=1)
        moving = [v for v, c in zip(speeds, world.categories, strict=True) if c.startswith("vehicle.") and v > 0.1]
        if moving:
            self._speed_sums[0] += world.ego.speed_mps
            self._speed_sums[1] += float(np.mean(moving))
            self._speed_sums[2] += 1

    def _close_speed_checkpoint(self) -> None:
        ego, traffic, n = self._speed_sums
        value = round(ego / traffic * 100.0, 2) if n and traffic else 100
        self.events[MIN_SPEED].append(f"Average speed is {value}% of the surrounding traffic's one")
        self._speed_sums = [0.0, 0.0, 0]

    def _in_route(self, xy: np.ndarray) -> None:
        stop = min(self._deviation_index + 6, len(self.route.xy))
        distances = np.linalg.norm(self.route.xy[self._deviation_index:stop] - xy, axis=1)
        closest = self._deviation_index + int(len(distances) - 1 - np.argmin(distances[::-1]))
        deviated = distances.min() >= DEVIATION_MAX_M
        if closest != self._deviation_index:
            if distances.min() >= DEVIATION_MAX_M / 2:
                self._out_of_route_m += self.cumulative_m[closest] - self.cumulative_m[self._deviation_index]
                deviated |= 100.0 * self._out_of_route_m / self.cumulative_m[-1] > DEVIATION_MAX_PERCENT
            self._deviation_index = closest
        if deviated and not self.failure:
            self.events[ROUTE_DEVIATION].append(f"Agent deviated from the route at {_where(xy)}")
            self.failure = "Agent deviated from the route"

    def _blocked(self, world: SimWorld) -> None:
        if world.ego.speed_mps >= BLOCKED_SPEED_MPS or self._last_moving_s is None:
            self._last_moving_s = world.time_s
        elif world.time_s - self._last_moving_s > BLOCKED_TIME_S and not self.failure:
            self.events[BLOCKED].append(f"Agent got blocked at {_where(world.ego.xy)}")
            self.failure = "Agent got blocked"

    def _route_timeout(self, xy: np.ndarray, t: float) -> None:
        previous = self._timeout.index
        index = self._timeout.advance(xy)
        if index > previous:
            speed = self.route.speed_limit_mps * TIMEOUT_SPEED_FRACTION
            self._timeout_s += (self.cumulative_m[index] - self.cumulative_m[previous]) / speed
        if t > self._timeout_s and not self.failure:
            self.events[ROUTE_TIMEOUT].append("Route timeout.")
            self.failure = "Agent timed out"

    def finish(self, failure: str = "") -> None:
        """End of the route: the last minimum-speed checkpoint (past 95 %), an external failure message."""
        if self.cumulative_m[self._speed.index] / self.cumulative_m[-1] > 0.95:
            self._close_speed_checkpoint()
        if failure and not self.failure:
            self.failure = failure

    # --- scores -------------------------------------------------------------------------------------
    def penalty(self) -> float:
        """The product of the infraction penalties (outside lanes by the fraction driven outside)."""
        value = 1.0
        for kind, factor in PENALTY_FACTORS.items():
            value *= factor ** len(self.events[kind])
        return value * (1.0 - self.outside_percent / 100.0)

    def status(self) -> str:
        if self.completed:
            return "Completed" if any(self.events.values()) else "Perfect"
        return "Failed" + (f" - {self.failure}" if self.failure else "")
