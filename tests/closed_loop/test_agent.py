"""VLGAAgent end to end without CARLA: a synthetic sensor dict, a fake planner with a known trajectory."""

import gzip
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from vlga.conventions.ego_status import ego_status_from_batch
from vlga.closed_loop import VLGAAgent, get_entry_point
from vlga.closed_loop.control import VehicleControl
from vlga.closed_loop.geo import GeoReference, compass_to_yaw, world_to_vlga
from vlga.config import ConfigError
from vlga.data.bench2drive import Bench2DriveDataset
from vlga.data.bench2drive.synth import SynthRoute, write_synth_route
from vlga.data.collate import collate_samples
from vlga.experts.action import HistoryStep

# The look-alike control is asserted here; tests/closed_loop/test_control.py covers the real one.
pytestmark = pytest.mark.usefixtures("without_carla")

GEO = GeoReference(lat_ref=42.0, lon_ref=2.0)
EGO_XY = np.array([100.0, 50.0])
EGO_YAW_DEG = 30.0
LANEFOLLOW = 4


class FakePlanner:
    def __init__(self, traj):
        self.traj = torch.as_tensor(traj, dtype=torch.float32)[None]
        self.calls = []

    def plan(self, batch, ego_status_source):
        self.calls.append((batch, ego_status_source, torch.is_autocast_enabled("cpu")))
        return self.traj


def _world(forward, right):
    """World point at (forward, right) metres of the ego pose used throughout."""
    c, s = math.cos(math.radians(EGO_YAW_DEG)), math.sin(math.radians(EGO_YAW_DEG))
    return EGO_XY + np.array([forward * c - right * s, forward * s + right * c])


def agent_with(tmp_path, monkeypatch, load_planner, route_fr, **cfg) -> VLGAAgent:
    """A VLGAAgent set up from an agent.yaml of ``cfg`` (on the CPU), ``load_planner`` standing in for the
    checkpoint loader, on route ``route_fr``."""
    monkeypatch.setattr("vlga.closed_loop.agent.load_planner", load_planner)
    cfg = {"planner_config": "model.yaml", "checkpoint": "model.safetensors", "device": "cpu",
           "image_size": "[18, 32]", **cfg}
    (tmp_path / "agent.yaml").write_text("".join(f"{k}: {v}\n" for k, v in cfg.items()))
    agent = VLGAAgent("localhost", 2000)
    agent.setup(str(tmp_path / "agent.yaml"))
    set_route(agent, route_fr)
    return agent


def _agent(tmp_path, monkeypatch, traj, route_fr, **cfg):
    planner = FakePlanner(traj)
    return agent_with(tmp_path, monkeypatch, lambda config, checkpoint, **_: planner, route_fr, **cfg), planner


def set_route(agent, route_fr):
    """Give the agent a global plan through (forward, right) metre offsets of the ego pose."""
    points = [_world(f, r) for f, r in [(0.0, 0.0), *route_fr]]
    gps = [({"lat": GEO.to_gnss(*p)[0], "lon": GEO.to_gnss(*p)[1], "z": 0.0}, LANEFOLLOW) for p in points]
    world = [(SimpleNamespace(location=SimpleNamespace(x=p[0], y=p[1], z=0.0)), LANEFOLLOW) for p in points]
    agent.set_global_plan(gps, world)


def _input(ego_xy=EGO_XY, speed=5.0):
    lat, lon = GEO.to_gnss(*ego_xy)
    compass = math.radians(EGO_YAW_DEG) + math.pi / 2
    data = {cam: (0, np.full((90, 160, 4), 128, np.uint8)) for cam in
            ("CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_FRONT_LEFT", "CAM_BACK", "CAM_BACK_LEFT", "CAM_BACK_RIGHT")}
    data["GPS"] = (0, np.array([lat, lon, 0.0]))
    data["IMU"] = (0, np.array([0.3, 0.1, 9.8, 0.0, 0.0, 0.05, compass]))
    data["SPEED"] = (0, {"speed": speed})
    return data


STRAIGHT = [(0.0, 5.0 * k) for k in range(1, 7)]
AHEAD = [(10.0 * k, 0.0) for k in range(1, 8)]


def test_straight_fast_plan_gives_throttle_and_no_steer(tmp_path, monkeypatch):
    agent, planner = _agent(tmp_path, monkeypatch, STRAIGHT, AHEAD)
    control = agent.run_step(_input(), 0.0)
    assert isinstance(control, VehicleControl) and get_entry_point() == "VLGAAgent"
    assert control.throttle > 0 and control.brake == 0.0 and control.steer == pytest.approx(0.0, abs=1e-9)
    batch, source, bf16 = planner.calls[0]
    assert source == "sensors" and bf16
    assert batch["images"].shape == (1, 6, 3, 18, 32) and batch["images"].dtype == torch.uint8
    assert batch["intrinsics"].shape == (1, 6, 3, 3) and batch["cam_to_lidar"].shape == (1, 6, 4, 4)
    assert batch["command"].item() == 2 and batch["command_b2d"].item() == 3
    # Next route point: 10 m straight ahead of the GNSS (= LiDAR) position.
    np.testing.assert_allclose(batch["target_point"][0].numpy(), [0.0, 10.0], atol=1e-4)
    np.testing.assert_allclose(batch["ego_velocity"][0].numpy(), [0.0, 5.0])
    np.testing.assert_allclose(batch["ego_accel"][0].numpy(), [0.1, 0.3], atol=1e-6)
    assert batch["ego_yaw_rate"].item() == pytest.approx(-0.05)
    assert not batch["ego_past_mask"].any()


def test_past_waypoints_accumulate(tmp_path, monkeypatch):
    agent, planner = _agent(tmp_path, monkeypatch, STRAIGHT, AHEAD)
    agent.run_step(_input(), 0.0)
    agent.run_step(_input(_world(2.5, 0.0)), 0.5)
    batch = planner.calls[1][0]
    assert batch["ego_past_mask"][0].tolist() == [False, False, False, True]
    np.testing.assert_allclose(batch["ego_past_traj"][0, 3].numpy(), [0.0, -2.5], atol=1e-4)


def test_converted_unidrivevla_weights_get_the_past_the_dataset_gives_them(tmp_path, monkeypatch):
    # 5 m/s straight ahead. A nuScenes keyframe with one earlier keyframe, or four, gets UniDriveVLA's
    # -1.5 ... 0 s history at 2.5 m a step (tests/data/test_unidrivevla_history.py is its golden); so must
    # the agent, from its first past position on (before it the dataset reads the next keyframe; the agent
    # has none).
    agent, planner = _agent(tmp_path, monkeypatch, STRAIGHT, AHEAD)
    history = HistoryStep("unidrivevla")
    expected = torch.tensor([[[0.0, -7.5], [0.0, -5.0], [0.0, -2.5], [0.0, 0.0]]])
    for k in range(5):
        agent.run_step(_input(_world(2.5 * k, 0.0)), 0.5 * k)
    for k in (1, 4):
        torch.testing.assert_close(history(planner.calls[k][0])["hist_traj"], expected, atol=1e-3, rtol=0)
    torch.testing.assert_close(history(planner.calls[0][0])["hist_traj"], torch.zeros(1, 4, 2))


def test_right_plan_steers_right(tmp_path, monkeypatch):
    right = [(0.5, 2.0), (1.5, 3.5), (3.0, 4.5), (5.0, 5.0), (7.0, 5.2), (9.0, 5.3)]
    route_right = [(3.0, 3.0), (5.0, 9.0), (5.0, 19.0)]
    agent, _ = _agent(tmp_path, monkeypatch, right, route_right)
    assert agent.run_step(_input(), 0.0).steer > 0.1


def test_zero_plan_brakes_and_without_ego_status_zeroes_it(tmp_path, monkeypatch):
    agent, planner = _agent(tmp_path, monkeypatch, np.zeros((6, 2)), AHEAD, ego_status_source="none",
                            dtype="float32")
    control = agent.run_step(_input(), 0.0)
    assert control.brake == 1.0 and control.throttle == 0.0
    batch, source, bf16 = planner.calls[0]
    assert source == "none" and not bf16
    assert not batch["ego_velocity"].any() and not batch["ego_accel"].any()
    assert batch["ego_yaw_rate"].item() == 0
    assert not batch["ego_angular_velocity"].any() and batch["ego_last_steer"].item() == 0


def test_bench2drive_status_from_sensors_and_last_steer_equals_the_datasets(tmp_path, monkeypatch):
    right = [(0.5, 2.0), (1.5, 3.5), (3.0, 4.5), (5.0, 5.0), (7.0, 5.2), (9.0, 5.3)]
    agent, planner = _agent(tmp_path, monkeypatch, right, [(3.0, 3.0), (5.0, 9.0), (5.0, 19.0)])
    steer = agent.run_step(_input(), 0.0).steer
    assert planner.calls[0][0]["ego_last_steer"].item() == 0 and steer > 0.1  # no control before the first
    # The recorded frame of a route driven with that control in force, and the same state on the sensors.
    write_synth_route(tmp_path / "b2d", SynthRoute(speed_mps=6.0, yaw_rate_dps=15.0, steer=steer,
                                                   gyro_roll_pitch_rps=(0.03, -0.02)))
    anno_file = tmp_path / "b2d" / SynthRoute().name / "anno" / "00007.json.gz"
    with gzip.open(anno_file, "rt") as f:
        anno = json.load(f)
    anno["acceleration"][0] = 1.25  # speeding up, so every status entry has a value of its own
    with gzip.open(anno_file, "wt") as f:
        json.dump(anno, f)
    sample = Bench2DriveDataset(tmp_path / "b2d", "all", (18, 32))[7]
    data = _input(speed=anno["speed"])
    data["IMU"] = (0, np.array([*anno["acceleration"], *anno["angular_velocity"], anno["theta"]]))
    agent.run_step(data, 0.1)
    sensed = ego_status_from_batch(planner.calls[1][0], "bench2drive")
    recorded = ego_status_from_batch(collate_samples([sample]), "bench2drive")
    assert recorded.abs().min() > 0
    torch.testing.assert_close(sensed, recorded)
    yaw_rate = planner.calls[1][0]["ego_yaw_rate"]
    torch.testing.assert_close(yaw_rate, sample["ego_yaw_rate"].reshape(1))


def test_bad_config_is_one_line(tmp_path, monkeypatch):
    with pytest.raises(ConfigError, match=r"agent\.yaml\.ego_status_source: 'gt' is not one of"):
        _agent(tmp_path, monkeypatch, STRAIGHT, AHEAD, ego_status_source="gt")


def test_geo_reference_round_trip_and_frames():
    lat, lon = GEO.to_gnss(1234.5, -987.6)
    recovered = GeoReference.from_pair(1234.5, -987.6, lat, lon)
    assert recovered.lat_ref == pytest.approx(42.0, abs=1e-9)
    assert recovered.lon_ref == pytest.approx(2.0, abs=1e-9)
    np.testing.assert_allclose(recovered.to_xy(lat, lon), [1234.5, -987.6], atol=1e-6)
    # Compass 90 deg (east) is CARLA yaw 0; a point 1 m along CARLA +y is then 1 m to the right.
    assert compass_to_yaw(math.pi / 2) == 0.0
    np.testing.assert_allclose(world_to_vlga(np.array([0.0, 1.0]), np.zeros(2), 0.0), [1.0, 0.0])
