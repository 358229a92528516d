"""Bench2Drive's command means one thing: the training sample's equals the agent's at the same pose."""

import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from vlga.closed_loop import VLGAAgent
from vlga.closed_loop.geo import GeoReference
from vlga.conventions.horizon import LEFT, RIGHT, STRAIGHT
from vlga.conventions.rig import CAMERAS
from vlga.data.bench2drive import Bench2DriveDataset
from vlga.data.bench2drive.synth import SynthRoute, ego_pose, write_synth_route

GEO = GeoReference(lat_ref=42.0, lon_ref=2.0)
LANEFOLLOW, TURN_LEFT, CHANGE_RIGHT = 4, 1, 6


class RecordingPlanner:
    def __init__(self):
        self.batches = []

    def plan(self, batch, ego_status_source):
        self.batches.append(batch)
        return torch.stack([torch.zeros(6), 2.5 * torch.arange(1, 7)], dim=-1)[None]


def _route_plan(route, options):
    """Route points every 5 m along the ego's (straight) path, starting 5 m behind it, with their options."""
    yaw = math.radians(route.start_yaw_deg)
    points = [np.array(route.start_xy) + (5.0 * k - 5.0) * np.array([math.cos(yaw), math.sin(yaw)])
              for k in range(len(options))]
    gps = [({"lat": GEO.to_gnss(*p)[0], "lon": GEO.to_gnss(*p)[1], "z": 0.0}, o)
           for p, o in zip(points, options)]
    world = [(SimpleNamespace(location=SimpleNamespace(x=p[0], y=p[1], z=0.0)), o)
             for p, o in zip(points, options)]
    return gps, world


def _drive(tmp_path, monkeypatch, route, options):
    """The agent at every recorded pose of ``route`` -> (its 3-way commands, its route RoadOptions)."""
    tmp_path.mkdir()
    planner = RecordingPlanner()
    monkeypatch.setattr("vlga.closed_loop.agent.load_planner", lambda config, checkpoint, **_: planner)
    (tmp_path / "agent.yaml").write_text("checkpoint: m.safetensors\ndevice: cpu\nimage_size: [18, 32]\n")
    agent = VLGAAgent("localhost", 2000)
    agent.set_global_plan(*_route_plan(route, options))
    agent.setup(str(tmp_path / "agent.yaml"))
    for frame in range(route.num_frames):
        t = frame / route.frame_rate_hz
        x, y, yaw_deg = ego_pose(route, t)
        lat, lon = GEO.to_gnss(x, y)
        data = {cam: (0, np.zeros((90, 160, 4), np.uint8)) for cam in CAMERAS}
        data["GPS"] = (0, np.array([lat, lon, 0.0]))
        data["IMU"] = (0, np.array([0.0, 0.0, 9.8, 0.0, 0.0, 0.0, math.radians(yaw_deg) + math.pi / 2]))
        data["SPEED"] = (0, {"speed": route.speed_mps})
        agent.run_step(data, t)
    commands = [int(b["command"]) for b in planner.batches]
    return commands, tuple(int(b["command_b2d"]) + 1 for b in planner.batches)


@pytest.mark.parametrize("options", [
    # Straight road, the route turns left ahead: the route says LEFT long before the trajectory bends.
    [LANEFOLLOW, LANEFOLLOW, LANEFOLLOW, TURN_LEFT, TURN_LEFT, TURN_LEFT, LANEFOLLOW, LANEFOLLOW],
    # A lane change to the right the ego has not started yet.
    [LANEFOLLOW, LANEFOLLOW, CHANGE_RIGHT, CHANGE_RIGHT, LANEFOLLOW, LANEFOLLOW, LANEFOLLOW, LANEFOLLOW],
])
def test_training_command_equals_the_agents_at_the_same_pose(tmp_path, monkeypatch, options):
    route = SynthRoute(speed_mps=5.0, num_frames=36)
    agent_commands, road_options = _drive(tmp_path / "agent", monkeypatch, route, options)
    assert len(set(agent_commands)) == 2 and set(agent_commands) <= {LEFT, RIGHT, STRAIGHT}
    # Bench2Drive records the route planner's option at each pose as command_near.
    write_synth_route(tmp_path / "data", replace(route, command_near=road_options))
    data = Bench2DriveDataset(tmp_path / "data", "all", (18, 32))
    assert [int(data[i]["command"]) for i in range(len(data))] == agent_commands
