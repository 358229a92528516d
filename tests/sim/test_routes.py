"""Routes follow the scene's scripted ego; the global plan is what the leaderboard hands an agent."""

import numpy as np
import pytest

from vlga.closed_loop.geo import GeoReference
from vlga.data.synth.world import KINDS
from vlga.data.synth.writer import SynthConfig, scene_scenario
from vlga.sim.carla_world import RoadOption
from vlga.sim.routes import global_plan, make_route, plan_sample_ids


@pytest.mark.parametrize("index", range(len(KINDS)))
def test_route_is_the_scripted_ego_path(index):
    route = make_route(index, seed=3, keyframes=12)
    scenario = scene_scenario(SynthConfig(keyframes_per_scene=12, seed=3), index)
    assert route.scenario.kind == scenario.kind == KINDS[(index + 3) % len(KINDS)]
    start_xy, start_yaw = scenario.ego_pose(np.array([0.0]))
    np.testing.assert_allclose(route.xy[0], start_xy[0], atol=1e-9)
    assert route.heading_rad[0] == pytest.approx(start_yaw[0])
    steps = np.linalg.norm(np.diff(route.xy, axis=0), axis=1)
    np.testing.assert_allclose(steps[:-1], 1.0, atol=5e-3)
    assert 0 < steps[-1] <= 1.0 + 5e-3
    # As far along the road as the scripted ego cruises in the scene's 5.5 s (a stop scene's route runs on).
    assert route.s_m[-1] == pytest.approx(route.speed_limit_mps * 5.5)
    if scenario.kind != "stop":  # the scripted ego cruises: the route ends where it is after the scene
        end_xy, _ = scenario.ego_pose(np.array([5.5]))
        np.testing.assert_allclose(route.xy[-1], end_xy[0], atol=1e-6)


def test_swerve_route_changes_lane_out_and_back():
    index = KINDS.index("swerve")
    route = make_route(index, seed=0, keyframes=20)
    options = np.array([int(o) for o in route.options])
    left = np.flatnonzero(options == RoadOption.CHANGELANELEFT)
    right = np.flatnonzero(options == RoadOption.CHANGELANERIGHT)
    assert len(left) and len(right) and left.max() < right.min()
    assert route.d_m[left[-1] + 1:right[0]].min() > 3.0  # in the oncoming lane between the changes
    truck = route.scenario.agents[0]
    assert route.s_m[left[0]] < truck.s0_m < route.s_m[right[-1]]


def test_plan_keeps_what_the_leaderboard_keeps():
    xy = np.stack([np.arange(130.0), np.zeros(130)], axis=-1)
    follow = (RoadOption.LANEFOLLOW,) * 130
    # First point; then the first point after more than 50 m travelled since the last kept one; the last.
    assert plan_sample_ids(xy, follow) == [0, 52, 104, 129]
    # Every lane-change point; the lane following after a change is no option change to the leaderboard.
    with_change = follow[:60] + (RoadOption.CHANGELANELEFT,) * 3 + follow[63:]
    assert plan_sample_ids(xy, with_change) == [0, 52, 60, 61, 62, 114, 129]


def test_global_plan_gnss_and_world_coordinates_agree():
    route = make_route(0, seed=0, keyframes=20)
    gps, world = global_plan(route)
    assert len(gps) == len(world) == len(route.xy)
    # The agent pins the geo-reference with the first pair; every other fix then maps onto its world point.
    first = world[0][0].location
    geo = GeoReference.from_pair(first.x, first.y, gps[0][0]["lat"], gps[0][0]["lon"])
    for (fix, option), (transform, option_w) in zip(gps[::10], world[::10], strict=True):
        np.testing.assert_allclose(geo.to_xy(fix["lat"], fix["lon"]), [transform.location.x, transform.location.y],
                                   atol=1e-6)
        assert option == option_w
    # CARLA's world is left-handed: north (synthetic +y) is CARLA -y, counter-clockwise yaw is negative.
    np.testing.assert_allclose([world[-1][0].location.x, world[-1][0].location.y], route.xy[-1] * [1, -1])
    assert world[-1][0].rotation.yaw == pytest.approx(-np.degrees(route.heading_rad[-1]))
