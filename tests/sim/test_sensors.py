"""The agent's sensors rendered from the world: the training data's images, CARLA's frames and units."""

import math

import numpy as np
import pytest

from vlga.closed_loop.geo import GeoReference, compass_to_yaw
from vlga.closed_loop.rigs import RIGS
from vlga.closed_loop.sensors import read_sensors, sensor_specs
from vlga.data.synth.render import render_camera
from vlga.data.synth.rig import cameras, lidar_to_ego
from vlga.data.synth.world import KINDS
from vlga.sim.carla_world import GEO_REFERENCE, carla_xy
from vlga.sim.routes import make_route
from vlga.sim.sensors import SensorSpecError, SensorSuite, camera_model, ego_pose
from vlga.sim.vehicle import VehicleState
from vlga.sim.world import SimWorld


def test_synthetic_rig_renders_exactly_what_the_demo_data_renders():
    route = make_route(KINDS.index("swerve"), seed=0, keyframes=20)
    world = SimWorld(route)
    world.time_s = 2.0
    world.ego = VehicleState(*route.xy[20], float(route.heading_rad[20]), 5.0)
    suite = SensorSuite(sensor_specs(RIGS["synth"]))
    data = suite.read(world)
    for cam in cameras((224, 400)):  # the generator's own camera models
        sensor = next(s for s in suite.sensors if s.id == cam.channel)
        cam_to_ego, k, hw = camera_model(sensor)
        np.testing.assert_allclose(cam_to_ego, cam.cam_to_ego, atol=1e-12)
        np.testing.assert_allclose(k, cam.k, atol=1e-12)
        expected = render_camera(ego_pose(world) @ cam.cam_to_ego, cam.k, hw, world.ground, *world.agent_boxes(),
                                 world.categories)
        frame, bgra = data[cam.channel]
        assert frame == world.frame and bgra.shape == (224, 400, 4) and bgra.dtype == np.uint8
        np.testing.assert_array_equal(bgra[:, :, 2::-1], expected)
        assert (bgra[:, :, 3] == 255).all()


def test_gnss_and_compass_locate_the_lidar_as_the_agent_reads_them():
    route = make_route(KINDS.index("curve_left"), seed=0, keyframes=20)
    world = SimWorld(route)
    yaw = 0.7
    world.ego = VehicleState(12.0, -3.0, yaw, 5.0, accel_mps2=1.0, lateral_accel_mps2=2.0, yaw_rate_rps=0.4)
    data = SensorSuite(sensor_specs(RIGS["synth"], cameras=False), gnss_noise_std_deg=0.0).read(world)
    frame = read_sensors(data, (8, 8), 0, cameras=())
    geo = GeoReference.from_pair(0.0, 0.0, *GEO_REFERENCE.to_gnss(0.0, 0.0))
    lidar_world = (ego_pose(world) @ lidar_to_ego())[:2, 3]  # the synthetic LIDAR_TOP origin
    np.testing.assert_allclose(geo.to_xy(frame.lat, frame.lon), carla_xy(lidar_world), atol=1e-6)
    assert compass_to_yaw(frame.compass) == pytest.approx(-yaw)  # CARLA yaw, clockwise
    # CARLA's IMU axes: x forward, y right; yaw rate clockwise positive.
    np.testing.assert_allclose(frame.accel, [1.0, -2.0, 9.81])
    assert frame.gyro[2] == pytest.approx(-0.4) and frame.speed == 5.0


def test_lidar_hits_a_box_ahead_and_to_the_right_in_carla_axes():
    route = make_route(KINDS.index("stop"), seed=0, keyframes=20)
    world = SimWorld(route)
    car = route.scenario.agents[0]  # the stopped car, ahead in the ego lane on a straight road
    suite = SensorSuite([{"type": "sensor.lidar.ray_cast", "id": "LIDAR", "x": 0.0, "y": 0.0, "z": 1.0,
                          "range": 80.0, "channels": 16, "upper_fov": 5.0, "lower_fov": -5.0,
                          "points_per_second": 36000, "rotation_frequency": 10.0}])
    points = suite.read(world)["LIDAR"][1]
    assert points.dtype == np.float32 and points.shape[1] == 4
    rear = car.s0_m - car.size_wlh[1] / 2
    ahead = points[(np.abs(points[:, 1]) < 0.9) & (points[:, 0] > 0) & (points[:, 2] > -0.9)]  # not the ground
    assert ahead[:, 0].min() == pytest.approx(rear, abs=0.05)
    np.testing.assert_allclose(ahead[:, 3], np.exp(-0.004 * np.linalg.norm(ahead[:, :3], axis=1)), rtol=1e-5)
    # Parked cars sit to the right of the ego lane (synthetic -y): CARLA's y is positive there.
    parked = points[(points[:, 2] > -0.5) & (points[:, 0] > 2.0) & (np.abs(points[:, 1]) > 2.5)]
    assert len(parked) and (parked[:, 1] > 0).mean() > 0.5


def test_unsupported_or_tilted_sensors_fail_with_their_name():
    with pytest.raises(SensorSpecError, match=r"sensors\(\)\[0\]: type 'sensor.other.radar'"):
        SensorSuite([{"type": "sensor.other.radar", "id": "RADAR"}])
    with pytest.raises(SensorSpecError, match="'CAM': roll and pitch must be 0"):
        SensorSuite([{"type": "sensor.camera.rgb", "id": "CAM", "pitch": -10.0}])
    with pytest.raises(SensorSpecError, match="not unique"):
        SensorSuite([{"type": "sensor.speedometer", "id": "S"}, {"type": "sensor.speedometer", "id": "S"}])
    assert math.isfinite(SensorSuite([{"type": "sensor.speedometer", "id": "S"}]).read(
        SimWorld(make_route(0, 0, 3)))["S"][1]["speed"])


def _gnss_fixes(suite: SensorSuite, world: SimWorld, n: int) -> np.ndarray:
    """``n`` GNSS readings of a world held still (its agents' boxes computed once)."""
    sensor = next(s for s in suite.sensors if s.type == "sensor.other.gnss")
    boxes = world.agent_boxes()
    world.agent_boxes = lambda t_s=None: boxes
    return np.stack([suite.read_one(sensor, world) for _ in range(n)])


def test_gnss_noise_has_the_harness_sigma_in_degrees_and_in_metres():
    route = make_route(KINDS.index("curve_left"), seed=0, keyframes=20)
    world = SimWorld(route)
    specs = sensor_specs(RIGS["synth"], cameras=False)
    exact = _gnss_fixes(SensorSuite(specs, gnss_noise_std_deg=0.0), world, 1)[0]
    fixes = _gnss_fixes(SensorSuite(specs, seed=3), world, 4000)  # the default: the leaderboard's 5e-6 deg
    error = fixes - exact
    # σ of a 4000-draw sample is within 1.1 % (1 s.e.) of the truth; 4 s.e. either way.
    np.testing.assert_allclose(error.std(axis=0), 5e-6, rtol=0.045)
    assert np.all(np.abs(error.mean(axis=0)) < 4 * 5e-6 / math.sqrt(4000))  # unbiased
    assert abs(np.corrcoef(error[:, 0], error[:, 1])[0, 1]) < 4 / math.sqrt(4000)  # lat, lon independent
    # In metres, through the agent's own GNSS -> world conversion: ~0.557 m north-south (CARLA y), and
    # 0.557 cos(42 deg) = 0.414 m east-west (CARLA x) at the world's geo-reference.
    geo = GeoReference.from_pair(0.0, 0.0, *GEO_REFERENCE.to_gnss(0.0, 0.0))
    metres = np.stack([geo.to_xy(lat, lon) for lat, lon, _ in fixes]) - geo.to_xy(exact[0], exact[1])
    north_m = math.radians(5e-6) * 6378137.0
    east_m = north_m * math.cos(math.radians(42.0))
    np.testing.assert_allclose(metres.std(axis=0), [east_m, north_m], rtol=0.045)


def test_gnss_noise_is_deterministic_per_seed_and_off_at_zero():
    route = make_route(KINDS.index("stop"), seed=0, keyframes=20)
    world = SimWorld(route)
    specs = sensor_specs(RIGS["synth"], cameras=False)
    a, b = (_gnss_fixes(SensorSuite(specs, seed=7), world, 5) for _ in range(2))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, _gnss_fixes(SensorSuite(specs, seed=8), world, 5))
    exact = _gnss_fixes(SensorSuite(specs, gnss_noise_std_deg=0.0, seed=7), world, 2)
    np.testing.assert_array_equal(exact[0], exact[1])
    assert np.abs(a - exact[0]).max() > 1e-7
    with pytest.raises(ValueError, match="gnss_noise_std_deg"):
        SensorSuite(specs, gnss_noise_std_deg=-1e-6)
