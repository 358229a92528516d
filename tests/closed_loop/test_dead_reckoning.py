"""Past waypoints by dead reckoning: its arithmetic on an analytic arc, and immunity to the harness's GNSS
noise."""

import math

import numpy as np
import pytest
from test_agent import AHEAD, GEO, STRAIGHT, FakePlanner, _input, set_route

from vlga.closed_loop import VLGAAgent
from vlga.closed_loop.ego_history import DeadReckoning, EgoHistory
from vlga.closed_loop.geo import world_to_vlga
from vlga.config import ConfigError

MOUNT_FORWARD_M = -0.39
DT_S = 0.05
#: The leaderboard's GNSS noise (agent_wrapper: noise_lat/lon_stddev), degrees.
GNSS_SIGMA_DEG = 5e-6


def arc_pose(t_s, speed=6.0, yaw_rate=0.4, yaw0=0.7):
    """Actor origin (x, y) and CARLA yaw on a circle driven at constant speed and yaw rate."""
    yaw = yaw0 + yaw_rate * t_s
    r = speed / yaw_rate
    return np.array([r * (math.sin(yaw) - math.sin(yaw0)), r * (math.cos(yaw0) - math.cos(yaw))]), yaw


def mount(origin, yaw):
    return origin + MOUNT_FORWARD_M * np.array([math.cos(yaw), math.sin(yaw)])


def test_dead_reckoned_past_waypoints_match_the_exact_ones_on_an_arc():
    odometry, history = DeadReckoning(MOUNT_FORWARD_M), EgoHistory()
    exact_history = EgoHistory()
    for k in range(61):
        t = k * DT_S
        origin, yaw = arc_pose(t)
        here = odometry.update(t, 6.0, yaw)
        past, mask = history.past_waypoints(t, here, yaw)
        exact, exact_mask = exact_history.past_waypoints(t, mount(origin, yaw), yaw)
        history.add(t, here)
        exact_history.add(t, mount(origin, yaw))
    assert mask.all() and exact_mask.all()
    # 6 m/s, 0.4 rad/s: the -2 s waypoint is about 12 m back and 2.4 m aside; trapezoid error ~ v w^2 dt^2.
    assert np.abs(exact[0]).max() > 10.0
    np.testing.assert_allclose(past, exact, atol=2e-3)


def _noisy_input(ego_xy, rng, speed=5.0):
    data = _input(ego_xy, speed)
    lat, lon = GEO.to_gnss(*ego_xy)
    noise = rng.normal(0.0, GNSS_SIGMA_DEG, size=2)
    data["GPS"] = (0, np.array([lat + noise[0], lon + noise[1], 0.0]))
    return data


@pytest.mark.parametrize("past_source, max_error_m", [("gnss", None), ("dead_reckoning", 1e-3)])
def test_past_waypoints_under_the_harness_gnss_noise(tmp_path, monkeypatch, past_source, max_error_m):
    planner = FakePlanner(STRAIGHT)
    monkeypatch.setattr("vlga.closed_loop.agent.load_planner", lambda config, checkpoint, **_: planner)
    (tmp_path / "agent.yaml").write_text(f"checkpoint: m.safetensors\ndevice: cpu\nimage_size: [18, 32]\n"
                                         f"dtype: float32\npast_source: {past_source}\n")
    agent = VLGAAgent("localhost", 2000)
    set_route(agent, AHEAD)
    agent.setup(str(tmp_path / "agent.yaml"))
    rng = np.random.default_rng(0)
    yaw = math.radians(30.0)
    start, heading = np.array([100.0, 50.0]), np.array([math.cos(yaw), math.sin(yaw)])
    for k in range(60):  # 5 m/s along the 30 deg heading _input's compass reports
        agent.run_step(_noisy_input(start + 5.0 * DT_S * k * heading, rng), DT_S * k)
    batch = planner.calls[-1][0]
    past = batch["ego_past_traj"][0].numpy()
    now = start + 5.0 * DT_S * 59 * heading
    exact = world_to_vlga(now - 5.0 * np.array([2.0, 1.5, 1.0, 0.5])[:, None] * heading, now, yaw)
    np.testing.assert_allclose(exact, [[0.0, -10.0], [0.0, -7.5], [0.0, -5.0], [0.0, -2.5]], atol=1e-9)
    assert batch["ego_past_mask"].all()
    error = np.abs(past - exact).max()
    if max_error_m is None:
        assert error > 0.1  # σ = 5e-6 deg is about 0.56 m per axis on each fix
    else:
        assert error < max_error_m


def test_unknown_past_source_is_one_line(tmp_path, monkeypatch):
    monkeypatch.setattr("vlga.closed_loop.agent.load_planner", lambda config, checkpoint, **_: None)
    (tmp_path / "agent.yaml").write_text("checkpoint: m.safetensors\npast_source: imu\n")
    message = r"agent\.yaml\.past_source: 'imu' is not one of gnss, dead_reckoning"
    with pytest.raises(ConfigError, match=message):
        VLGAAgent("localhost", 2000).setup(str(tmp_path / "agent.yaml"))
