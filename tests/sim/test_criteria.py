"""Leaderboard criteria on scripted drives: perfect, crashing, off-road, stuck and lost."""

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from vlga.data.synth.world import KINDS
from vlga.sim.criteria import BLOCKED, COLLISION_VEHICLE, MIN_SPEED, OUTSIDE_LANES, ROUTE_DEVIATION, RouteCriteria
from vlga.sim.drive import AgentSpec, run_route
from vlga.sim.routes import make_route
from vlga.sim.world import SimWorld, footprints, overlapping


class Scripted:
    """A leaderboard-shaped agent whose controls are a function of the tick."""

    def __init__(self, controls):
        self.controls, self.ticks = controls, 0

    def set_global_plan(self, gps, world):
        self.plan = world

    def setup(self, path):
        pass

    def sensors(self):
        return []

    def run_step(self, input_data, timestamp):
        self.ticks += 1
        steer, throttle, brake = self.controls(self.ticks)
        return SimpleNamespace(steer=steer, throttle=throttle, brake=brake, hand_brake=False)

    def destroy(self):
        pass


def scripted(controls):
    return AgentSpec("scripted", lambda host, port: Scripted(controls), "")


def test_a_perfect_drive_along_the_route_completes_it():
    route = make_route(KINDS.index("curve_left"), seed=0, keyframes=12)
    world, criteria = SimWorld(route), RouteCriteria(route)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(route.xy, axis=0), axis=1))])
    for k in range(1, 400):
        # Exactly on the route at the speed limit, heading along it, and on past its end.
        at = route.speed_limit_mps * 0.05 * k
        x, y = np.interp(at, arc, route.xy[:, 0]), np.interp(at, arc, route.xy[:, 1])
        beyond = max(at - arc[-1], 0.0) * route.forward[-1]
        world.time_s += 0.05
        world.ego = replace(world.ego, x_m=x + beyond[0], y_m=y + beyond[1],
                            yaw_rad=float(np.interp(at, arc, route.heading_rad)))
        criteria.update(world, [])
        if criteria.done:
            break
    criteria.finish()
    assert criteria.completed and criteria.completion_percent == 100.0 and criteria.penalty() == 1.0
    assert {k for k, v in criteria.events.items() if v} <= {MIN_SPEED}
    assert criteria.status() in ("Completed", "Perfect")
    # Route completion needs the last point: it finished within the tick that passed it.
    assert world.time_s == pytest.approx(arc[-1] / route.speed_limit_mps, abs=0.06)


def test_full_throttle_into_the_stopped_car_is_a_vehicle_collision():
    route = make_route(KINDS.index("stop"), seed=0, keyframes=20)
    car, params = route.scenario.agents[0], SimWorld(route).params
    # 8 s: the car is still standing (it drives on 1 s after the 9.5 s scene).
    record, ticks, _ = run_route(0, route, scripted(lambda k: (0.0, 1.0, 0.0)), max_ticks=160)
    assert record["status"] == "Failed - TickRuntime" and len(ticks) == 160
    [message] = record["infractions"][COLLISION_VEHICLE]  # pushing on against it counts once
    assert message.startswith("Agent collided against object with type=vehicle.car and id=100 at (x=")
    x = float(message.split("(x=")[1].split(",")[0])
    # The straight road runs along +x: the rear axle stopped where the box met the car's rear bumper.
    contact = car.s0_m - car.size_wlh[1] / 2 - params.centre_ahead_m - params.length_m / 2
    assert contact - 0.6 < x <= contact
    assert record["scores"]["score_penalty"] == pytest.approx(0.6)
    assert record["scores"]["score_composed"] == pytest.approx(0.6 * record["scores"]["score_route"])


def test_the_ego_cannot_drive_through_a_box():
    route = make_route(KINDS.index("stop"), seed=0, keyframes=20)
    world = SimWorld(route)
    control = SimpleNamespace(steer=0.0, throttle=1.0, brake=0.0)
    for _ in range(200):
        world.tick(control, 0.05)
        boxes = footprints(*world.agent_boxes())
        assert not overlapping(world.ego_box(), boxes).any()


def test_driving_beside_the_road_is_outside_the_route_lanes():
    # Straight ahead on a right curve leaves the road; the penalty is the fraction driven outside.
    route = make_route(KINDS.index("curve_right"), seed=0, keyframes=20)
    record, _, _ = run_route(0, route, scripted(lambda k: (0.0, 0.0, 0.0)), max_ticks=300)
    [message] = record["infractions"][OUTSIDE_LANES]
    metres = float(message.split(" ")[8])
    percent = float(message.split("(")[1].split("%")[0])
    assert metres > 5 and 0 < percent < 100
    factor = 0.6 ** len(record["infractions"]["collisions_vehicle"]) * 0.65 ** len(
        record["infractions"]["collisions_layout"]) * 0.5 ** len(record["infractions"]["collisions_pedestrian"])
    assert record["scores"]["score_penalty"] == pytest.approx(factor * (1 - percent / 100), abs=1e-4)


def test_standing_still_for_60_s_is_blocked():
    route = make_route(KINDS.index("follow"), seed=0, keyframes=20)
    record, ticks, _ = run_route(0, route, scripted(lambda k: (0.0, 0.0, 1.0)))
    assert record["status"] == "Failed - Agent got blocked" and len(record["infractions"][BLOCKED]) == 1
    # It stops within ~3 s of full braking from the limit, then waits 60 s (20 Hz).
    stop_s = route.speed_limit_mps / 8.0 + 0.5
    assert 60.0 < record["meta"]["duration_game"] < 60.0 + stop_s + 1.0 and len(ticks) == round(
        record["meta"]["duration_game"] / 0.05)


def test_driving_away_from_the_route_is_a_deviation():
    route = make_route(KINDS.index("follow"), seed=0, keyframes=20)
    # Turn left for a second, then straight on: the ego leaves the road at about 50 degrees.
    record, _, _ = run_route(0, route, scripted(lambda k: (-0.3 if k < 20 else 0.0, 0.3, 0.0)))
    assert record["status"] == "Failed - Agent deviated from the route"
    where = record["infractions"][ROUTE_DEVIATION][0]
    assert where.startswith("Agent deviated from the route at (x=")
    x, y = (float(v.split("=")[1]) for v in where.split("(")[1].split(",")[:2])
    assert np.min(np.linalg.norm(route.xy * [1, -1] - [x, y], axis=1)) > 25.0
    assert record["scores"]["score_route"] < 100.0


def test_collisions_are_counted_as_the_leaderboard_counts_them():
    from vlga.sim.world import Contact

    route = make_route(KINDS.index("follow"), seed=0, keyframes=20)
    world, criteria = SimWorld(route), RouteCriteria(route)

    def contact_at(t, x, agent, speed=3.0):
        world.time_s, world.ego = t, replace(world.ego, x_m=x, y_m=0.0)
        criteria._collisions(world, [Contact(agent, speed)])

    contact_at(1.0, 10.0, agent=0)
    contact_at(2.0, 12.0, agent=1)  # within 5 m of the last collision: the same collision
    contact_at(3.0, 18.0, agent=0)  # the same agent within 5 s: the same collision
    contact_at(4.0, 30.0, agent=2, speed=0.05)  # standing: not the ego's fault
    contact_at(7.0, 40.0, agent=0)  # 6 s later, far away: a new collision
    assert route.scenario.agents[0].category == "vehicle.car"
    assert [k for k, v in criteria.events.items() for _ in v] == [COLLISION_VEHICLE, COLLISION_VEHICLE]
    assert criteria.penalty() == pytest.approx(0.6**2)
